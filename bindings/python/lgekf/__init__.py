"""lgekf: an Extended Kalman Filter on matrix Lie groups for human motion (Python bindings).

A thin ctypes layer over the C API (include/lgekf.h); numpy arrays in and out, float64.

    import lgekf
    model = lgekf.Model.from_urdf_string(urdf_text, layout_json)
    f = lgekf.Filter(model, lgekf.Config(marker_std=0.002))
    for frame in frames:                  # (markers, 3) metres, NaN row = occluded
        f.predict(1 / 120)
        f.update_markers(frame)
    R = f.joint_rotations()               # (lie joints, 3, 3), model.lie_joint_names order

Conventions are the C API's: SI units, z-up world, right perturbations, quaternions (w, x, y, z),
the flat state layout of ``lgekf_get_state`` (per-joint tangent logs at ``Joint.offset``).
Every failing call raises :class:`LgekfError` carrying the status and the library's message; the
filter is then unchanged. A model is immutable and may be shared by threads and filters; a
filter is used by one thread at a time.
"""

import ctypes
import enum
from collections import namedtuple
from ctypes import (
    byref,
    c_char_p,
    c_double,
    c_int32,
    c_size_t,
    c_uint8,
    c_uint64,
    c_void_p,
    create_string_buffer,
)

import numpy as np

from . import _native
from ._native import ABI_VERSION, AbiMismatchError
from ._native import Config as _ConfigStruct
from .batch import TrialsFailed, track_files  # noqa: F401  (batch runs of the CLI)

__version__ = "0.1.0"

_lib = _native.lib

__all__ = [
    "ABI_VERSION",
    "AbiMismatchError",
    "Config",
    "EulerOrder",
    "Filter",
    "Joint",
    "JointKind",
    "LgekfError",
    "MarkerStatus",
    "MarkerUpdate",
    "Model",
    "Observability",
    "Representation",
    "Status",
    "abi_version",
    "library_version",
]


class Status(enum.IntEnum):
    """``lgekf_status``."""

    OK = 0
    NULL_POINTER = 1
    SIZE_MISMATCH = 2
    NON_FINITE = 3
    INVALID_DT = 4
    INVALID_CONFIG = 5
    UNKNOWN_NAME = 6
    INDEX_OUT_OF_RANGE = 7
    INVALID_URDF = 8
    INVALID_LAYOUT = 9
    IO_ERROR = 10
    INVALID_ARGUMENT = 11
    NOT_POSITIVE_DEFINITE = 12
    NOT_ENOUGH_MARKERS = 13
    POISONED = 14
    PANIC = 15
    NUMERICAL_FAILURE = 16


class JointKind(enum.IntEnum):
    FIXED = 0
    REVOLUTE = 1
    PRISMATIC = 2
    SPHERICAL = 3
    FLOATING = 4


class Representation(enum.IntEnum):
    LIE = 0
    EULER = 1


class EulerOrder(enum.IntEnum):
    XYZ = 0
    XZY = 1
    YXZ = 2
    YZX = 3
    ZXY = 4
    ZYX = 5


class MarkerUpdate(enum.IntEnum):
    EKF = 0
    UKF = 1


class MarkerStatus(enum.IntEnum):
    USED = 0
    OCCLUDED = 1
    REJECTED = 2


class LgekfError(Exception):
    """A call failed: ``status`` is a :class:`Status`, ``message`` the library's reason."""

    def __init__(self, status, message):
        try:
            status = Status(status)
        except ValueError:
            pass
        self.status = status
        self.message = message
        name = status.name if isinstance(status, Status) else str(status)
        super().__init__(f"{name}: {message}")


def _check(status):
    if status != 0:
        message = _lib.lgekf_last_error_message().decode("utf-8", "replace")
        raise LgekfError(status, message)


def library_version():
    """Version of the loaded shared library, e.g. ``"0.1.0"``."""
    return _lib.lgekf_version().decode()


def abi_version():
    """C ABI version of the loaded shared library (checked equal to :data:`ABI_VERSION` at import)."""
    return _lib.lgekf_abi_version()


def _text(s, what):
    if s is None:
        return None
    if isinstance(s, bytes):
        return s
    if not isinstance(s, str):
        raise TypeError(f"{what} must be str or bytes")
    return s.encode("utf-8")


def _input(values):
    """A contiguous float64 copy (or view) of ``values`` and its pointer and length."""
    a = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    return a, a.ctypes.data_as(_native._D), a.size


def _out(n):
    a = np.empty(n, dtype=np.float64)
    return a, a.ctypes.data_as(_native._D)


def _size(fn, handle, *args):
    out = c_size_t()
    _check(fn(handle, *args, byref(out)))
    return out.value


Joint = namedtuple("Joint", "name kind dof offset parent child")
Joint.__doc__ = "A joint: kind is a JointKind; its coordinates are [offset, offset + dof)."

Observability = namedtuple(
    "Observability",
    "rank dof singular_values unobservable_joints markers_on_axes state_rank directions",
    defaults=(0, ()),
)
Observability.__doc__ = (
    "Observability of markers and IMUs (paper eq. 24 with the gyroscope and accelerometer Lie "
    "derivatives): rank over the positions (of dof) and over the state (of 3 dof), joint and "
    "marker names, and the directions the layout cannot see in words."
)


class Config(_ConfigStruct):
    """Filter settings, starting from the library defaults; keyword arguments override fields.

    ``Config(representation=Representation.EULER, marker_std=1e-3, gravity=(0, 0, -9.81))``
    """

    def __init__(self, **overrides):
        super().__init__()
        _check(_lib.lgekf_config_default(byref(self)))
        for key, value in overrides.items():
            setattr(self, key, value)

    def __setattr__(self, key, value):
        if key not in {f[0] for f in _ConfigStruct._fields_}:
            raise AttributeError(f"lgekf.Config has no field {key!r}")
        if key == "gravity":
            value = (c_double * 3)(*[float(v) for v in value])
        super().__setattr__(key, value)

    def __repr__(self):
        fields = ", ".join(
            f"{name}={list(getattr(self, name)) if name == 'gravity' else getattr(self, name)!r}"
            for name, _ in _ConfigStruct._fields_
        )
        return f"Config({fields})"


class Model:
    """An immutable skeleton with its markers and IMUs (``lgekf_model``)."""

    def __init__(self, handle):
        """Wraps a handle owned by this object; use the ``from_*`` constructors."""
        self._handle = c_void_p(handle)
        try:
            self._read()
        except Exception:
            self.close()
            raise

    @staticmethod
    def _flags(floating_base, fuse):
        return (1 if floating_base else 0) | (0 if fuse else 2)

    @classmethod
    def from_urdf_string(cls, urdf, layout_json=None, floating_base=False, fuse=True):
        """Loads URDF text with an optional JSON sensor layout (see docs/sensor_layout.md)."""
        out = c_void_p()
        _check(
            _lib.lgekf_model_from_urdf_string(
                _text(urdf, "urdf"),
                _text(layout_json, "layout_json"),
                cls._flags(floating_base, fuse),
                byref(out),
            )
        )
        return cls(out.value)

    @classmethod
    def from_urdf_file(cls, urdf_path, layout_path=None, floating_base=False, fuse=True):
        """Loads a URDF file with an optional JSON sensor-layout file."""
        out = c_void_p()
        _check(
            _lib.lgekf_model_from_urdf_file(
                _text(str(urdf_path), "urdf_path"),
                _text(None if layout_path is None else str(layout_path), "layout_path"),
                cls._flags(floating_base, fuse),
                byref(out),
            )
        )
        return cls(out.value)

    @classmethod
    def from_osim_file(cls, osim_path, marker_set_path=None):
        """Loads an OpenSim 4 or 3.x .osim model, optionally adding an OpenSim marker-set XML."""
        out = c_void_p()
        _check(
            _lib.lgekf_model_from_osim_file(
                _text(str(osim_path), "osim_path"),
                _text(None if marker_set_path is None else str(marker_set_path), "marker_set_path"),
                byref(out),
            )
        )
        return cls(out.value)

    def _names(self, count_fn, name_fn):
        out = []
        for i in range(_size(count_fn, self._handle)):
            p = c_char_p()
            _check(name_fn(self._handle, i, byref(p)))
            out.append(p.value.decode("utf-8"))
        return out

    def _read(self):
        h = self._handle
        self.dof = _size(_lib.lgekf_model_dof, h)
        rep = c_int32()
        _check(_lib.lgekf_model_representation(h, byref(rep)))
        self.representation = Representation(rep.value)
        self.joint_names = self._names(_lib.lgekf_model_joint_count, _lib.lgekf_model_joint_name)
        self.link_names = self._names(_lib.lgekf_model_link_count, _lib.lgekf_model_link_name)
        self.marker_names = self._names(_lib.lgekf_model_marker_count, _lib.lgekf_model_marker_name)
        self.imu_names = self._names(_lib.lgekf_model_imu_count, _lib.lgekf_model_imu_name)
        self.lie_joint_names = self._names(
            _lib.lgekf_model_lie_joint_count, _lib.lgekf_model_lie_joint_name
        )
        joints = []
        for i, name in enumerate(self.joint_names):
            kind = c_int32()
            _check(_lib.lgekf_model_joint_kind(h, i, byref(kind)))
            parent, child = c_size_t(), c_size_t()
            _check(_lib.lgekf_model_joint_links(h, i, byref(parent), byref(child)))
            joints.append(
                Joint(
                    name,
                    JointKind(kind.value),
                    _size(_lib.lgekf_model_joint_dof, h, c_size_t(i)),
                    _size(_lib.lgekf_model_joint_offset, h, c_size_t(i)),
                    parent.value,
                    child.value,
                )
            )
        self.joints = joints

    @property
    def handle(self):
        """The raw ``lgekf_model*`` (None once closed)."""
        return self._handle.value

    def _h(self):
        if not self._handle.value:
            raise ValueError("lgekf.Model is closed")
        return self._handle

    def _index(self, fn, name):
        return _size(fn, self._h(), _text(name, "name"))

    def joint_index(self, name):
        return self._index(_lib.lgekf_model_joint_index, name)

    def link_index(self, name):
        return self._index(_lib.lgekf_model_link_index, name)

    def marker_index(self, name):
        return self._index(_lib.lgekf_model_marker_index, name)

    def imu_index(self, name):
        return self._index(_lib.lgekf_model_imu_index, name)

    def marker_position(self, index):
        """(link index, position in the link frame (3,))."""
        link = c_size_t()
        xyz, p = _out(3)
        _check(_lib.lgekf_model_marker_position(self._h(), index, byref(link), p, 3))
        return link.value, xyz

    def forward_kinematics(self, q):
        """World pose of every link at positions ``q`` (dof): array (links, 4, 4)."""
        qa, qp, qn = _input(q)
        out, op = _out(16 * len(self.link_names))
        _check(_lib.lgekf_model_forward_kinematics(self._h(), qp, qn, op, out.size))
        return out.reshape(-1, 4, 4)

    def marker_positions(self, q):
        """World position of every marker at positions ``q``: array (markers, 3)."""
        qa, qp, qn = _input(q)
        out, op = _out(3 * len(self.marker_names))
        _check(_lib.lgekf_model_marker_positions(self._h(), qp, qn, op, out.size))
        return out.reshape(-1, 3)

    def observability(self, q, use_markers=None, omega=None, alpha=None, use_imus=None,
                      gravity=None):
        """Observability of the markers and IMUs at positions ``q`` and rates ``omega``,
        ``alpha`` (zero = at rest when omitted); boolean masks select sensors (all by default).
        """
        qa, qp, qn = _input(q)
        u8 = _native._U8

        def mask(values):
            if values is None:
                return None, None, 0
            a = np.ascontiguousarray(values, dtype=np.uint8).reshape(-1)
            return a, a.ctypes.data_as(u8), a.size

        def optional(values):
            if values is None:
                return None, None, 0
            return _input(values)

        um, ump, umn = mask(use_markers)
        ui, uip, uin = mask(use_imus)
        wa, wp, wn = optional(omega)
        aa, ap, an = optional(alpha)
        ga, gp, gn = optional(gravity)
        rank, state_rank, needed = c_size_t(), c_size_t(), c_size_t()
        sv, svp = _out(3 * self.dof)
        nj, nm = len(self.joint_names), len(self.marker_names)
        ju = np.zeros(nj, dtype=np.uint8)
        args = [self._h(), qp, qn, wp, wn, ap, an, ump, umn, uip, uin, gp, gn]
        _check(
            _lib.lgekf_model_sensor_observability(
                *args, byref(rank), byref(state_rank), None, 0, None, 0, None, 0,
                byref(needed),
            )
        )
        text = create_string_buffer(needed.value)
        _check(
            _lib.lgekf_model_sensor_observability(
                *args, byref(rank), byref(state_rank), svp, sv.size,
                ju.ctypes.data_as(u8), nj, text, needed.value, byref(needed),
            )
        )
        ma = np.zeros(nm, dtype=np.uint8)
        if nm > 0:
            mr = c_size_t()
            _check(
                _lib.lgekf_model_observability(
                    self._h(), qp, qn, ump, umn, byref(mr), None, 0, None, 0,
                    ma.ctypes.data_as(u8), nm,
                )
            )
        lines = text.value.decode("utf-8")
        return Observability(
            rank.value,
            self.dof,
            sv,
            [n for n, f in zip(self.joint_names, ju) if f],
            [n for n, f in zip(self.marker_names, ma) if f],
            state_rank.value,
            tuple(lines.split("\n")) if lines else (),
        )

    def calibrate(self, frames, max_frames=0):
        """Calibrates this template to the subject in ``frames`` (array (frames, markers, 3) or
        (frames, 3·markers), m, NaN = occluded): joint centres, segment lengths and marker
        positions (``docs/calibration.md``). Returns ``(Model, CalibrationReport)``."""
        a = np.ascontiguousarray(frames, dtype=np.float64)
        n = a.shape[0] if a.ndim > 1 else (1 if a.size else 0)
        a = a.reshape(-1)
        out = c_void_p()
        report = _native.CalibrationReport()
        _check(
            _lib.lgekf_calibrate(
                self._h(), a.ctypes.data_as(_native._D), a.size, n, int(max_frames),
                byref(out), byref(report),
            )
        )
        return Model(out.value), report

    def _text_form(self, fn):
        needed = c_size_t()
        _check(fn(self._h(), None, 0, byref(needed)))
        buf = ctypes.create_string_buffer(needed.value)
        _check(fn(self._h(), buf, needed.value, byref(needed)))
        return buf.value.decode("utf-8")

    def to_urdf(self):
        """The skeleton as URDF text (``from_urdf_string`` reads it back; sensors: ``layout_json``)."""
        return self._text_form(_lib.lgekf_model_to_urdf)

    def layout_json(self):
        """The markers and IMUs as a JSON sensor layout."""
        return self._text_form(_lib.lgekf_model_layout_json)

    def close(self):
        """Frees the model now (filters created from it keep working)."""
        if self._handle.value:
            _lib.lgekf_model_destroy(self._handle)
            self._handle = c_void_p()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self):
        return (
            f"lgekf.Model({self.representation.name}, {len(self.joint_names)} joints, "
            f"dof {self.dof}, {len(self.marker_names)} markers, {len(self.imu_names)} IMUs)"
        )


class Filter:
    """An LG-EKF (or Euler EKF / UKF) over a model (``lgekf_filter``)."""

    def __init__(self, model, config=None, **overrides):
        if config is None:
            config = Config(**overrides)
        elif overrides:
            raise TypeError("give either a Config or keyword overrides, not both")
        out = c_void_p()
        _check(_lib.lgekf_create(model._h(), byref(config), byref(out)))
        self._handle = c_void_p(out.value)
        self.model = None
        try:
            self.model = Model(self._call_out_model())
        except Exception:
            self.close()
            raise
        self.dof = self.model.dof
        dim = c_size_t()
        _check(_lib.lgekf_filter_state_dim(self._h(), byref(dim)))
        #: 3·dof, plus 3·imus with the gyroscope bias state (Config.estimate_gyro_bias).
        self.state_dim = dim.value

    def _call_out_model(self):
        out = c_void_p()
        _check(_lib.lgekf_filter_model(self._h(), byref(out)))
        return out.value

    def _h(self):
        if not self._handle.value:
            raise ValueError("lgekf.Filter is closed")
        return self._handle

    def predict(self, dt):
        """Propagates by ``dt`` seconds (constant-acceleration model, eqs. 6–8)."""
        _check(_lib.lgekf_predict(self._h(), float(dt)))

    def update_markers(self, xyz):
        """Marker update with (markers, 3) or flat world positions; NaN = occluded. Returns
        the number of markers used."""
        a, p, n = _input(xyz)
        used = c_size_t()
        _check(_lib.lgekf_update_markers(self._h(), p, n, byref(used)))
        return used.value

    def update_imu(self, gyro, accel):
        """IMU update with (imus, 3) gyroscope (rad/s) and accelerometer (m/s²) samples in the
        sensor frames; a NaN row = dropout. Returns the number of IMUs used."""
        g, gp, gn = _input(gyro)
        a, ap, an = _input(accel)
        used = c_size_t()
        _check(_lib.lgekf_update_imu(self._h(), gp, gn, ap, an, byref(used)))
        return used.value

    def initialize_from_markers(self, xyz):
        """Resets the state to the pose that best explains one marker frame."""
        a, p, n = _input(xyz)
        _check(_lib.lgekf_initialize_from_markers(self._h(), p, n))

    @property
    def state(self):
        """``(q, omega, alpha)``, each (dof,): positions as per-joint tangent logs, body-frame
        velocities and accelerations."""
        q, qp = _out(self.dof)
        w, wp = _out(self.dof)
        a, ap = _out(self.dof)
        _check(_lib.lgekf_get_state(self._h(), qp, self.dof, wp, self.dof, ap, self.dof))
        return q, w, a

    def set_state(self, q, omega, alpha, covariance=None):
        """Replaces the mean (and the covariance, (n, n), when given). Nothing changes on error."""
        qa, qp, qn = _input(q)
        wa, wp, wn = _input(omega)
        aa, ap, an = _input(alpha)
        if covariance is None:
            ca, cp, cn = None, None, 0
        else:
            ca, cp, cn = _input(covariance)  # row-major (C order)
        _check(_lib.lgekf_set_state(self._h(), qp, qn, wp, wn, ap, an, cp, cn))

    def _vector(self, fn, n):
        out, p = _out(n)
        _check(fn(self._h(), p, n))
        return out

    @property
    def velocities(self):
        return self._vector(_lib.lgekf_get_velocities, self.dof)

    @property
    def accelerations(self):
        return self._vector(_lib.lgekf_get_accelerations, self.dof)

    @property
    def covariance(self):
        """Tangent covariance, (n, n), n = state_dim, order [θ; ω; α; b]."""
        n = self.state_dim
        return self._vector(_lib.lgekf_get_covariance, n * n).reshape(n, n)

    def joint_rotations(self):
        """(lie joints, 3, 3) rotation of every joint of the Lie form (model.lie_joint_names)."""
        nl = len(self.model.lie_joint_names)
        return self._vector(_lib.lgekf_get_joint_rotations, 9 * nl).reshape(nl, 3, 3)

    def joint_quaternions(self):
        """(lie joints, 4) unit quaternions (w, x, y, z)."""
        nl = len(self.model.lie_joint_names)
        return self._vector(_lib.lgekf_get_joint_quaternions, 4 * nl).reshape(nl, 4)

    def predicted_markers(self):
        """(markers, 3) world marker positions at the mean."""
        m = len(self.model.marker_names)
        return self._vector(_lib.lgekf_get_predicted_markers, 3 * m).reshape(m, 3)

    @property
    def marker_nis(self):
        return self._vector(_lib.lgekf_get_marker_nis, len(self.model.marker_names))

    @property
    def marker_status(self):
        """Per marker, a :class:`MarkerStatus` value (int32 array) from the last update."""
        m = len(self.model.marker_names)
        out = np.empty(m, dtype=np.int32)
        _check(_lib.lgekf_get_marker_status(self._h(), out.ctypes.data_as(_native._I32), m))
        return out

    @property
    def gate_suspended(self):
        """True if the last update used lagging markers that the χ² gate alone would reject."""
        out = c_uint8()
        _check(_lib.lgekf_get_gate_suspended(self._h(), byref(out)))
        return bool(out.value)

    @property
    def reinit_count(self):
        """Automatic re-initialisations so far (the filter was lost and restarted itself)."""
        out = c_uint64()
        _check(_lib.lgekf_get_reinit_count(self._h(), byref(out)))
        return out.value

    @property
    def reinitialized(self):
        """True if the last marker update re-initialised the filter from its frame."""
        out = c_uint8()
        _check(_lib.lgekf_get_reinitialized(self._h(), byref(out)))
        return bool(out.value)

    @property
    def gyro_bias(self):
        """(imus, 3) gyroscope bias estimates, rad/s, sensor frame ((0, 3) without bias state)."""
        nb = self.state_dim - 3 * self.dof
        return self._vector(_lib.lgekf_get_gyro_bias, nb).reshape(-1, 3)

    @property
    def marker_weights(self):
        """(markers,) weight of each marker (1 by default; see set_marker_weights)."""
        return self._vector(_lib.lgekf_get_marker_weights, len(self.model.marker_names))

    def set_marker_weights(self, weights):
        """Per-marker weights (markers,): σᵢ = marker_std/√wᵢ, 0 ignores the marker."""
        _a, p, n = _input(weights)
        _check(_lib.lgekf_set_marker_weights(self._h(), p, n))

    def set_gyro_bias(self, bias, std=0.0):
        """Replaces the bias mean ((imus, 3)); with std > 0 also its covariance std²·I."""
        _a, p, n = _input(bias)
        _check(_lib.lgekf_set_gyro_bias(self._h(), p, n, float(std)))

    def initialize_gyro_bias_from_still(self, gyro):
        """Bias = mean gyro over a still window ((frames, imus, 3) or (frames, 3·imus)).

        Returns the number of IMUs set; a window that moves raises (Status.INVALID_ARGUMENT)."""
        _a, p, n = _input(gyro)
        out = c_size_t()
        _check(_lib.lgekf_initialize_gyro_bias_from_still(self._h(), p, n, byref(out)))
        return out.value

    def initialize_gyro_bias_from_first_still(self, gyro, accel, dt):
        """Finds the first still period of whole IMU recordings (gyro, accel: (frames, imus, 3) or
        (frames, 3·imus); dt the sample interval) and sets the biases from it.

        Returns the period's frames as a range, or None when there is none (nothing changed)."""
        _g, gp, gn = _input(gyro)
        _a, ap, an = _input(accel)
        if gn != an:
            raise ValueError("gyro and accel must have the same shape")
        start, end = c_size_t(), c_size_t()
        _check(_lib.lgekf_initialize_gyro_bias_from_first_still(
            self._h(), gp, ap, gn, float(dt), byref(start), byref(end)))
        return range(start.value, end.value) if end.value > start.value else None

    @property
    def imu_nis(self):
        out = c_double()
        _check(_lib.lgekf_get_imu_nis(self._h(), byref(out)))
        return out.value

    def close(self):
        if self._handle.value:
            _lib.lgekf_destroy(self._handle)
            self._handle = c_void_p()
        if getattr(self, "model", None) is not None:
            self.model.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

