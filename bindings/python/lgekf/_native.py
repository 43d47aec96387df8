"""ctypes declarations of the C API in include/lgekf.h, and where the shared library is found.

The library is looked up in this order:
1. the path in the environment variable ``LGEKF_LIBRARY``;
2. ``liblgekf.so`` / ``liblgekf.dylib`` / ``lgekf.dll`` next to this package;
3. the system loader (``ctypes.util.find_library("lgekf")``, e.g. via ``LD_LIBRARY_PATH``).

At load the library's ``lgekf_abi_version()`` must equal :data:`ABI_VERSION` (the header's
``LGEKF_ABI_VERSION`` these declarations follow); otherwise importing ``lgekf`` raises
:class:`AbiMismatchError` before any other call.
"""

import ctypes
import ctypes.util
import os
from ctypes import (
    POINTER,
    c_char_p,
    c_double,
    c_int32,
    c_size_t,
    c_uint8,
    c_uint32,
    c_uint64,
    c_void_p,
)

_NAMES = ("liblgekf.so", "liblgekf.dylib", "lgekf.dll")

#: The C ABI these declarations follow: ``LGEKF_ABI_VERSION`` of include/lgekf.h.
ABI_VERSION = 3


class AbiMismatchError(ImportError):
    """The shared library does not implement the C ABI this binding was written for."""


def check_abi(library, path):
    """Returns ``library``'s ``lgekf_abi_version()``; raises :class:`AbiMismatchError` unless it
    exists and equals :data:`ABI_VERSION`."""
    try:
        fn = library.lgekf_abi_version
    except AttributeError:
        raise AbiMismatchError(
            f"lgekf: {path} has no lgekf_abi_version(): it is not liblgekf, or a liblgekf older "
            f"than this binding (which needs C ABI version {ABI_VERSION}); use the library built "
            "from the same lgekf release as the binding"
        ) from None
    fn.argtypes = []
    fn.restype = c_uint32
    found = fn()
    if found != ABI_VERSION:
        raise AbiMismatchError(
            f"lgekf: {path} has C ABI version {found}, but this binding needs version "
            f"{ABI_VERSION}; use the library built from the same lgekf release as the binding"
        )
    return found


def _library_path():
    env = os.environ.get("LGEKF_LIBRARY")
    if env:
        return env
    here = os.path.dirname(os.path.abspath(__file__))
    for name in _NAMES:
        candidate = os.path.join(here, name)
        if os.path.exists(candidate):
            return candidate
    found = ctypes.util.find_library("lgekf")
    if found:
        return found
    raise OSError(
        "lgekf: shared library not found; set LGEKF_LIBRARY to the path of liblgekf.so "
        "(cargo build puts it in target/debug or target/release) or copy it next to the package"
    )


class CalibrationReport(ctypes.Structure):
    """``lgekf_calibration_report``: what ``lgekf_calibrate`` found (residuals in metres)."""

    _fields_ = [
        ("frames_used", c_size_t),
        ("iterations", c_size_t),
        ("mean_before", c_double),
        ("mean_after", c_double),
        ("poorly_fitting", c_size_t),
    ]


class Config(ctypes.Structure):
    """``lgekf_config``: filter settings in SI units (see the header for each field)."""

    _fields_ = [
        ("representation", c_int32),
        ("euler_order", c_int32),
        ("marker_update", c_int32),
        ("marker_iterations", c_uint32),
        ("marker_std", c_double),
        ("gyro_std", c_double),
        ("accel_std", c_double),
        ("jerk_rotation", c_double),
        ("jerk_translation", c_double),
        ("initial_position_std", c_double),
        ("initial_velocity_std", c_double),
        ("initial_acceleration_std", c_double),
        ("gate_chi2", c_double),
        ("gravity", c_double * 3),
        ("adapt_noise", c_uint32),
        ("max_abs_coordinate", c_double),
        ("max_abs_rate", c_double),
        ("max_abs_accel", c_double),
        ("max_dt", c_double),
        ("auto_reinit", c_uint32),
        ("reinit_occlusion", c_double),
        ("reinit_nis", c_double),
        ("reinit_nis_time", c_double),
        ("ukf_kappa", c_double),
        ("heading_consistent", c_uint32),
        ("estimate_gyro_bias", c_uint32),
        ("gyro_bias_walk", c_double),
        ("initial_gyro_bias_std", c_double),
        ("base_accel_time_constant", c_double),
        ("base_velocity_time_constant", c_double),
    ]


_PATH = _library_path()
lib = ctypes.CDLL(_PATH)
check_abi(lib, _PATH)

_D = POINTER(c_double)
_U8 = POINTER(c_uint8)
_U64 = POINTER(c_uint64)
_I32 = POINTER(c_int32)
_SZ = POINTER(c_size_t)
_MODEL = c_void_p
_FILTER = c_void_p

# name: (argtypes, restype); restype None means lgekf_status (c_int32).
_SIGNATURES = {
    "lgekf_version": ([], c_char_p),
    "lgekf_abi_version": ([], c_uint32),
    "lgekf_last_error_message": ([], c_char_p),
    "lgekf_status_string": ([c_int32], c_char_p),
    "lgekf_model_from_urdf_string": ([c_char_p, c_char_p, c_uint32, POINTER(_MODEL)], None),
    "lgekf_model_from_urdf_file": ([c_char_p, c_char_p, c_uint32, POINTER(_MODEL)], None),
    "lgekf_model_from_osim_file": ([c_char_p, c_char_p, POINTER(_MODEL)], None),
    "lgekf_model_destroy": ([_MODEL], "void"),
    "lgekf_model_dof": ([_MODEL, _SZ], None),
    "lgekf_model_representation": ([_MODEL, _I32], None),
    "lgekf_model_joint_count": ([_MODEL, _SZ], None),
    "lgekf_model_joint_name": ([_MODEL, c_size_t, POINTER(c_char_p)], None),
    "lgekf_model_joint_kind": ([_MODEL, c_size_t, _I32], None),
    "lgekf_model_joint_dof": ([_MODEL, c_size_t, _SZ], None),
    "lgekf_model_joint_offset": ([_MODEL, c_size_t, _SZ], None),
    "lgekf_model_joint_links": ([_MODEL, c_size_t, _SZ, _SZ], None),
    "lgekf_model_joint_index": ([_MODEL, c_char_p, _SZ], None),
    "lgekf_model_link_count": ([_MODEL, _SZ], None),
    "lgekf_model_link_name": ([_MODEL, c_size_t, POINTER(c_char_p)], None),
    "lgekf_model_link_index": ([_MODEL, c_char_p, _SZ], None),
    "lgekf_model_marker_count": ([_MODEL, _SZ], None),
    "lgekf_model_marker_name": ([_MODEL, c_size_t, POINTER(c_char_p)], None),
    "lgekf_model_marker_index": ([_MODEL, c_char_p, _SZ], None),
    "lgekf_model_marker_position": ([_MODEL, c_size_t, _SZ, _D, c_size_t], None),
    "lgekf_model_imu_count": ([_MODEL, _SZ], None),
    "lgekf_model_imu_name": ([_MODEL, c_size_t, POINTER(c_char_p)], None),
    "lgekf_model_imu_index": ([_MODEL, c_char_p, _SZ], None),
    "lgekf_model_lie_joint_count": ([_MODEL, _SZ], None),
    "lgekf_model_lie_joint_name": ([_MODEL, c_size_t, POINTER(c_char_p)], None),
    "lgekf_model_forward_kinematics": ([_MODEL, _D, c_size_t, _D, c_size_t], None),
    "lgekf_model_marker_positions": ([_MODEL, _D, c_size_t, _D, c_size_t], None),
    "lgekf_model_observability": (
        [_MODEL, _D, c_size_t, _U8, c_size_t, _SZ, _D, c_size_t, _U8, c_size_t, _U8, c_size_t],
        None,
    ),
    "lgekf_calibrate": (
        [_MODEL, _D, c_size_t, c_size_t, c_uint32, POINTER(_MODEL), POINTER(CalibrationReport)],
        None,
    ),
    "lgekf_model_to_urdf": ([_MODEL, c_char_p, c_size_t, _SZ], None),
    "lgekf_model_layout_json": ([_MODEL, c_char_p, c_size_t, _SZ], None),
    "lgekf_model_sensor_observability": (
        [_MODEL, _D, c_size_t, _D, c_size_t, _D, c_size_t, _U8, c_size_t, _U8, c_size_t, _D,
         c_size_t, _SZ, _SZ, _D, c_size_t, _U8, c_size_t, c_char_p, c_size_t, _SZ],
        None,
    ),
    "lgekf_config_default": ([POINTER(Config)], None),
    "lgekf_create": ([_MODEL, POINTER(Config), POINTER(_FILTER)], None),
    "lgekf_destroy": ([_FILTER], "void"),
    "lgekf_filter_model": ([_FILTER, POINTER(_MODEL)], None),
    "lgekf_filter_dof": ([_FILTER, _SZ], None),
    "lgekf_filter_state_dim": ([_FILTER, _SZ], None),
    "lgekf_predict": ([_FILTER, c_double], None),
    "lgekf_update_markers": ([_FILTER, _D, c_size_t, _SZ], None),
    "lgekf_update_imu": ([_FILTER, _D, c_size_t, _D, c_size_t, _SZ], None),
    "lgekf_initialize_from_markers": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_state": ([_FILTER, _D, c_size_t, _D, c_size_t, _D, c_size_t], None),
    "lgekf_set_state": (
        [_FILTER, _D, c_size_t, _D, c_size_t, _D, c_size_t, _D, c_size_t],
        None,
    ),
    "lgekf_get_velocities": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_accelerations": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_covariance": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_joint_rotations": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_joint_quaternions": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_predicted_markers": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_marker_nis": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_marker_status": ([_FILTER, _I32, c_size_t], None),
    "lgekf_get_gate_suspended": ([_FILTER, _U8], None),
    "lgekf_get_reinit_count": ([_FILTER, _U64], None),
    "lgekf_get_reinitialized": ([_FILTER, _U8], None),
    "lgekf_get_imu_nis": ([_FILTER, _D], None),
    "lgekf_get_gyro_bias": ([_FILTER, _D, c_size_t], None),
    "lgekf_set_gyro_bias": ([_FILTER, _D, c_size_t, c_double], None),
    "lgekf_set_marker_weights": ([_FILTER, _D, c_size_t], None),
    "lgekf_get_marker_weights": ([_FILTER, _D, c_size_t], None),
    "lgekf_initialize_gyro_bias_from_still": ([_FILTER, _D, c_size_t, _SZ], None),
    "lgekf_initialize_gyro_bias_from_first_still": (
        [_FILTER, _D, _D, c_size_t, c_double, _SZ, _SZ], None),
}

for _name, (_args, _res) in _SIGNATURES.items():
    _fn = getattr(lib, _name)
    _fn.argtypes = _args
    _fn.restype = None if _res == "void" else (c_int32 if _res is None else _res)
