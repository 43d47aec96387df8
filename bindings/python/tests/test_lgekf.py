"""Tests of the Python bindings: the flow on a small arm, the gimbal-lock scenario (DESIGN §5.1)
and bad inputs (status, message, state unchanged)."""

import math

import numpy as np
import pytest

import lgekf
from lgekf import LgekfError, Status

ARM_URDF = """<robot name="arm">
  <link name="torso"/><link name="upper"/><link name="fore"/>
  <joint name="shoulder" type="spherical"><origin xyz="0 0 0"/>
    <parent link="torso"/><child link="upper"/></joint>
  <joint name="elbow" type="continuous"><origin xyz="0 0 -0.3"/><axis xyz="0 1 0"/>
    <parent link="upper"/><child link="fore"/></joint>
</robot>"""

ARM_LAYOUT = """{"markers": [
  {"name": "u1", "link": "upper", "position": [0.04, 0.0, -0.05]},
  {"name": "u2", "link": "upper", "position": [0.0, 0.05, -0.15]},
  {"name": "u3", "link": "upper", "position": [-0.04, 0.0, -0.25]},
  {"name": "f1", "link": "fore", "position": [0.04, 0.0, -0.05]},
  {"name": "f2", "link": "fore", "position": [0.0, 0.04, -0.15]},
  {"name": "f3", "link": "fore", "position": [-0.03, 0.0, -0.28]}],
 "imus": [{"name": "fore_imu", "link": "fore", "position": [0.0, 0.03, -0.1]}]}"""

GIMBAL_URDF = """<robot name="gimbal"><link name="base"/><link name="body"/>
  <joint name="ball" type="spherical"><parent link="base"/><child link="body"/></joint></robot>"""

GIMBAL_LAYOUT = """{"markers": [
  {"name": "m1", "link": "body", "position": [0.3, 0.0, 0.1]},
  {"name": "m2", "link": "body", "position": [0.0, 0.2, 0.25]}]}"""

Q_TRUE = np.array([0.3, -0.2, 0.5, 0.7])


@pytest.fixture
def arm():
    with lgekf.Model.from_urdf_string(ARM_URDF, ARM_LAYOUT) as m:
        yield m


def rot(axis, angle):
    """Rotation about a unit axis (Rodrigues)."""
    k = np.array(
        [[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]], dtype=float
    )
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def quintic(tau):
    t = min(max(tau, 0.0), 1.0)
    return t**3 * (10 - 15 * t + 6 * t * t)


def d_f(r_est, r_gt):
    """D_F = ||I - R_e^T R_gt||_F (paper eq. 33)."""
    return np.linalg.norm(np.eye(3) - r_est.T @ r_gt)


def test_version_matches_the_package():
    assert lgekf.library_version() == lgekf.__version__


def test_model_queries(arm):
    assert arm.dof == 4
    assert arm.representation == lgekf.Representation.LIE
    assert arm.joint_names == ["shoulder", "elbow"]
    assert [j.kind for j in arm.joints] == [lgekf.JointKind.SPHERICAL, lgekf.JointKind.REVOLUTE]
    assert [(j.dof, j.offset) for j in arm.joints] == [(3, 0), (1, 3)]
    assert arm.marker_names == ["u1", "u2", "u3", "f1", "f2", "f3"]
    assert arm.imu_names == ["fore_imu"]
    assert arm.link_names == ["torso", "upper", "fore"]
    assert arm.lie_joint_names == ["shoulder", "elbow"]
    assert arm.joint_index("elbow") == 1
    assert arm.marker_index("f2") == 4
    assert arm.imu_index("fore_imu") == 0
    assert arm.link_index("fore") == 2
    link, pos = arm.marker_position(4)
    assert link == 2 and np.array_equal(pos, [0.0, 0.04, -0.15])


def test_forward_kinematics_places_the_markers(arm):
    T = arm.forward_kinematics(Q_TRUE)
    z = arm.marker_positions(Q_TRUE)
    assert T.shape == (3, 4, 4) and np.array_equal(T[:, 3], np.tile([0, 0, 0, 1.0], (3, 1)))
    for i in range(len(arm.marker_names)):
        link, local = arm.marker_position(i)
        np.testing.assert_allclose(T[link, :3, :3] @ local + T[link, :3, 3], z[i], atol=1e-14)


def test_observability(arm):
    full = arm.observability(Q_TRUE)
    assert full.rank == 4 and full.unobservable_joints == [] and full.markers_on_axes == []
    assert np.all(np.diff(full.singular_values) <= 0)
    upper_only = arm.observability(Q_TRUE, use_markers=[1, 1, 1, 0, 0, 0], use_imus=[0])
    assert upper_only.rank == 3 and upper_only.unobservable_joints == ["elbow"]
    assert upper_only.state_rank == 9 and upper_only.directions == ("elbow (rotation about its axis)",)


def test_observability_with_imus_only():
    """An IMU-only layout is not rank 0 (issue 20): the arm's IMUs see all but the heading."""
    layout = """{"imus": [{"name": "u", "link": "upper", "position": [0.03, 0.0, -0.1]},
        {"name": "f", "link": "fore", "position": [0.0, 0.03, -0.1]}]}"""
    with lgekf.Model.from_urdf_string(ARM_URDF, layout) as m:
        rest = m.observability(np.zeros(4))
        assert (rest.rank, rest.dof) == (3, 4) and rest.markers_on_axes == []
        assert rest.directions == ("whole-body heading (rotation about the vertical)",)
        assert rest.unobservable_joints == ["shoulder"]
        moving = m.observability(Q_TRUE, omega=[0.5, -0.3, 0.2, 1.0], alpha=[0.1, 0.2, 0.0, -0.5])
        assert moving.directions[0].startswith("whole-body heading")
        with pytest.raises(LgekfError) as e:
            m.observability(Q_TRUE, omega=[0.5])
        assert e.value.status == Status.SIZE_MISMATCH


def test_config_defaults_and_overrides():
    c = lgekf.Config()
    assert c.representation == lgekf.Representation.LIE and c.marker_std == 0.005
    assert list(c.gravity) == [0.0, 0.0, -9.81] and c.marker_iterations == 1 and c.adapt_noise == 1
    c = lgekf.Config(marker_std=1e-3, gravity=(0, 0, -9.8), representation=lgekf.Representation.EULER)
    assert c.marker_std == 1e-3 and list(c.gravity) == [0, 0, -9.8] and c.representation == 1
    with pytest.raises(AttributeError):
        lgekf.Config(marker_sdt=1.0)
    c = lgekf.Config()
    assert c.auto_reinit == 1 and c.max_dt == 1.0 and c.max_abs_coordinate == 1e4
    assert (c.reinit_occlusion, c.reinit_nis, c.reinit_nis_time) == (0.5, 100.0, 0.25)
    assert c.heading_consistent == 1


def test_flow_tracks_a_static_arm(arm):
    z = arm.marker_positions(Q_TRUE)
    with lgekf.Filter(arm, marker_std=1e-3) as f:
        for _ in range(200):
            f.predict(0.01)
            used = f.update_markers(z)
        assert used == 6
        np.testing.assert_allclose(f.predicted_markers(), z, atol=1e-6)
        q, w, a = f.state
        np.testing.assert_allclose(q, Q_TRUE, atol=1e-5)
        assert np.all(f.marker_status == lgekf.MarkerStatus.USED)
        assert np.all(np.isfinite(f.marker_nis)) and not f.gate_suspended
        assert f.reinit_count == 0 and not f.reinitialized
        P = f.covariance
        # [θ; ω; α] of 4 dof and the forearm IMU's gyroscope bias
        assert f.state_dim == 15
        assert P.shape == (15, 15) and np.array_equal(P, P.T) and np.all(np.diag(P) > 0)
        R = f.joint_rotations()
        quat = f.joint_quaternions()
        w_, x, y, zq = quat[0]
        R_q = np.array(
            [
                [1 - 2 * (y * y + zq * zq), 2 * (x * y - w_ * zq), 2 * (x * zq + w_ * y)],
                [2 * (x * y + w_ * zq), 1 - 2 * (x * x + zq * zq), 2 * (y * zq - w_ * x)],
                [2 * (x * zq - w_ * y), 2 * (y * zq + w_ * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        np.testing.assert_allclose(R[0], R_q, atol=1e-12)
        np.testing.assert_allclose(R[1], rot([0, 1, 0], Q_TRUE[3]), atol=1e-5)
        # occlusion
        z_occ = z.copy()
        z_occ[1] = np.nan
        f.predict(0.01)
        assert f.update_markers(z_occ) == 5
        assert f.marker_status[1] == lgekf.MarkerStatus.OCCLUDED and np.isnan(f.marker_nis[1])
        # per-marker weights: 0 ignores a marker; bad weights are refused and change nothing
        np.testing.assert_array_equal(f.marker_weights, np.ones(6))
        f.set_marker_weights([1, 1, 1, 0, 2, 1])
        f.predict(0.01)
        assert f.update_markers(z) == 5 and f.marker_status[3] == lgekf.MarkerStatus.OCCLUDED
        with pytest.raises(LgekfError) as e:
            f.set_marker_weights([1, 1, -1, 1, 1, 1])
        assert e.value.status == Status.INVALID_ARGUMENT
        np.testing.assert_array_equal(f.marker_weights, [1, 1, 1, 0, 2, 1])
        f.set_marker_weights(np.ones(6))
        # IMU update and dropout
        assert f.update_imu([[0.0, 0.0, 0.0]], [[0.0, 0.0, 9.81]]) == 1
        assert f.imu_nis >= 0
        assert f.update_imu([[np.nan, 0.0, 0.0]], [[0.0, 0.0, 9.81]]) == 0
        # set_state / state round trip with a row-major covariance
        P = np.diag(np.arange(1, 16) * 0.01)
        P[0, 1] = P[1, 0] = 0.001
        f.set_state([0.1, 0.2, -0.3, 0.4], [1, 2, 3, 4], [-1, -2, -3, -4], P)
        q, w, a = f.state
        np.testing.assert_allclose(q, [0.1, 0.2, -0.3, 0.4], atol=1e-12)
        assert np.array_equal(w, [1, 2, 3, 4]) and np.array_equal(a, [-1, -2, -3, -4])
        np.testing.assert_allclose(f.covariance, P, atol=1e-15)
        f.initialize_from_markers(z)
        np.testing.assert_allclose(f.state[0], Q_TRUE, atol=1e-6)
        # gyroscope bias: set, read back, initialise from a still window; a moving one is refused
        f.set_gyro_bias([0.01, -0.02, 0.03], std=0.05)
        np.testing.assert_array_equal(f.gyro_bias, [[0.01, -0.02, 0.03]])
        still = np.tile([0.02, 0.0, -0.01], (50, 1))
        assert f.initialize_gyro_bias_from_still(still) == 1
        np.testing.assert_allclose(f.gyro_bias, [[0.02, 0.0, -0.01]], atol=1e-15)
        moving = still.copy()
        moving[10:20, 0] += 1.0
        with pytest.raises(LgekfError) as e:
            f.initialize_gyro_bias_from_still(moving)
        assert e.value.status == Status.INVALID_ARGUMENT
        np.testing.assert_allclose(f.gyro_bias, [[0.02, 0.0, -0.01]], atol=1e-15)
        # the first still period of a whole recording: 1 s moving, then 1 s still at 100 Hz
        t = np.arange(200)
        gyro = np.tile([0.004, -0.006, 0.002], (200, 1))
        gyro[:100] = 0.8 * np.sin(0.2 * t[:100, None] + np.arange(3))
        accel = np.tile([0.0, 0.0, 9.81], (200, 1))
        assert f.initialize_gyro_bias_from_first_still(gyro[:100], accel[:100], 0.01) is None
        r = f.initialize_gyro_bias_from_first_still(gyro, accel, 0.01)
        assert 100 <= r.start <= 110 and r.stop == 200
        np.testing.assert_allclose(f.gyro_bias, [[0.004, -0.006, 0.002]], atol=1e-12)


def test_euler_filter_runs_on_the_euler_model(arm):
    with lgekf.Filter(arm, representation=lgekf.Representation.EULER) as f:
        assert f.model.representation == lgekf.Representation.EULER
        assert len(f.model.joint_names) == 4 and f.model.lie_joint_names == ["shoulder", "elbow"]
        assert f.dof == 4 and f.joint_rotations().shape == (2, 3, 3)


def gimbal_max_df(representation):
    p = np.array([[0.3, 0.0, 0.1], [0.0, 0.2, 0.25]])
    config = lgekf.Config(
        representation=representation,
        euler_order=lgekf.EulerOrder.XYZ,
        marker_std=1e-4,
        jerk_rotation=1e4,
        initial_position_std=1e-3,
        initial_velocity_std=1e-3,
        initial_acceleration_std=1e-3,
    )
    with lgekf.Model.from_urdf_string(GIMBAL_URDF, GIMBAL_LAYOUT) as m, lgekf.Filter(m, config) as f:
        worst = 0.0
        for k in range(1, 201):
            t = 0.01 * k
            r_gt = rot([0, 0, 1], math.pi / 2 * quintic(t - 1)) @ rot([0, 1, 0], math.pi / 2 * quintic(t))
            f.predict(0.01)
            f.update_markers(p @ r_gt.T)
            worst = max(worst, d_f(f.joint_rotations()[0], r_gt))
        return worst


def test_gimbal_lock_lie_ekf_stays_on_the_truth_and_euler_ekf_does_not():
    lie = gimbal_max_df(lgekf.Representation.LIE)
    euler = gimbal_max_df(lgekf.Representation.EULER)
    print(f"gimbal lock (Python), max D_F: LG-EKF {lie:.3e}, Euler EKF {euler:.3e}")
    assert lie <= 1e-3
    assert euler >= 10 * lie


def snapshot(f):
    q, w, a = f.state
    return np.concatenate([q, w, a, f.covariance.ravel()])


def test_bad_inputs_raise_with_status_and_message_and_change_nothing(arm):
    def fails(status, fn, *args):
        with pytest.raises(LgekfError) as e:
            fn(*args)
        assert e.value.status == status, e.value
        assert e.value.message
        print(f"{status.name}: {e.value.message}")

    # loading
    fails(Status.INVALID_URDF, lgekf.Model.from_urdf_string, "<robot name='x'><link name=")
    fails(Status.INVALID_LAYOUT, lgekf.Model.from_urdf_string, ARM_URDF, '{"markers": [')
    fails(
        Status.INVALID_LAYOUT,
        lgekf.Model.from_urdf_string,
        ARM_URDF,
        '{"markers": [{"name": "m", "link": "nowhere", "position": [0, 0, 0]}]}',
    )
    fails(Status.IO_ERROR, lgekf.Model.from_urdf_file, "/nonexistent.urdf")
    fails(Status.IO_ERROR, lgekf.Model.from_osim_file, "/nonexistent.osim")
    fails(Status.INVALID_ARGUMENT, lgekf.Model.from_urdf_string, b"<robot name='\xff'/>")
    # queries
    fails(Status.UNKNOWN_NAME, arm.joint_index, "knee")
    fails(Status.UNKNOWN_NAME, arm.marker_index, "LSHO")
    fails(Status.INDEX_OUT_OF_RANGE, arm.marker_position, 6)
    fails(Status.SIZE_MISMATCH, arm.forward_kinematics, [0.0, 0.0, 0.0])
    fails(Status.NON_FINITE, arm.marker_positions, [0.0, np.nan, 0.0, 0.0])
    # configuration
    fails(Status.INVALID_CONFIG, lgekf.Filter, arm, lgekf.Config(marker_std=-1.0))
    fails(Status.INVALID_CONFIG, lgekf.Filter, arm, lgekf.Config(gate_chi2=float("nan")))
    fails(Status.INVALID_CONFIG, lgekf.Filter, arm, lgekf.Config(representation=7))
    fails(Status.INVALID_CONFIG, lgekf.Filter, arm, lgekf.Config(adapt_noise=2))
    fails(Status.INVALID_CONFIG, lgekf.Filter, arm, lgekf.Config(auto_reinit=2))
    fails(Status.INVALID_CONFIG, lgekf.Filter, arm, lgekf.Config(max_dt=0.0))

    z = arm.marker_positions(Q_TRUE)
    with lgekf.Filter(arm) as f:
        for _ in range(5):
            f.predict(0.01)
            f.update_markers(z)
        before = snapshot(f)
        for dt in (0.0, -0.01, float("nan"), float("inf")):
            fails(Status.INVALID_DT, f.predict, dt)
        fails(Status.SIZE_MISMATCH, f.update_markers, z[:5])
        bad = z.copy()
        bad[2, 1] = np.inf
        fails(Status.NON_FINITE, f.update_markers, bad)
        fails(Status.NOT_ENOUGH_MARKERS, f.initialize_from_markers, np.full((6, 3), np.nan))
        fails(Status.SIZE_MISMATCH, f.update_imu, [0.0, 0.0], [0.0, 0.0, 9.81])
        fails(Status.NON_FINITE, f.update_imu, [0.0, 0.0, 0.0], [0.0, np.inf, 9.81])
        fails(Status.SIZE_MISMATCH, f.set_state, [0.0] * 3, [0.0] * 4, [0.0] * 4)
        fails(Status.NON_FINITE, f.set_state, [0.0, np.nan, 0, 0], [0.0] * 4, [0.0] * 4)
        fails(Status.NOT_POSITIVE_DEFINITE, f.set_state, [0.0] * 4, [0.0] * 4, [0.0] * 4, np.ones((15, 15)))
        fails(Status.SIZE_MISMATCH, f.set_state, [0.0] * 4, [0.0] * 4, [0.0] * 4, np.eye(11))
        assert np.array_equal(snapshot(f), before, equal_nan=True)
        # occlusion is normal input
        assert f.update_markers(np.full((6, 3), np.nan)) == 0


def test_library_is_found_next_to_the_package(tmp_path):
    """Without LGEKF_LIBRARY, a liblgekf.so beside the package is loaded."""
    import os
    import shutil
    import subprocess
    import sys

    pkg = tmp_path / "lgekf"
    shutil.copytree(os.path.dirname(lgekf.__file__), pkg, ignore=shutil.ignore_patterns("__pycache__"))
    os.symlink(os.path.abspath(lgekf._native._library_path()), pkg / "liblgekf.so")
    env = {k: v for k, v in os.environ.items() if k != "LGEKF_LIBRARY"}
    env["PYTHONPATH"] = str(tmp_path)
    run = subprocess.run(
        [sys.executable, "-c", "import lgekf; print(lgekf.__file__, lgekf.library_version())"],
        env=env, cwd=tmp_path, capture_output=True, text=True,
    )
    assert run.returncode == 0, run.stderr
    out = run.stdout.split()
    assert out[0].startswith(str(tmp_path)) and out[1] == lgekf.__version__


def _header_abi_version():
    import os
    import re

    header = os.path.join(os.path.dirname(__file__), "..", "..", "..", "include", "lgekf.h")
    with open(header) as f:
        return int(re.search(r"^#define LGEKF_ABI_VERSION (\d+)$", f.read(), re.M).group(1))


def test_abi_version_of_library_binding_and_header_agree():
    assert lgekf.abi_version() == lgekf.ABI_VERSION == _header_abi_version()


def test_abi_check_refuses_another_version_and_a_library_without_it():
    class FakeFunction:
        def __init__(self, value):
            self.value = value

        def __call__(self):
            return self.value

    class FakeLibrary:
        def __init__(self, value):
            self.lgekf_abi_version = FakeFunction(value)

    assert lgekf._native.check_abi(FakeLibrary(lgekf.ABI_VERSION), "x") == lgekf.ABI_VERSION
    with pytest.raises(lgekf.AbiMismatchError, match=r"libfake.so has C ABI version 99, but this binding needs version " + str(lgekf.ABI_VERSION)):
        lgekf._native.check_abi(FakeLibrary(99), "libfake.so")
    with pytest.raises(lgekf.AbiMismatchError, match="has no lgekf_abi_version"):
        lgekf._native.check_abi(object(), "libother.so")


def test_import_fails_clearly_on_a_library_that_is_not_lgekf():
    """LGEKF_LIBRARY pointing at another shared library (libm): the import stops with the reason."""
    import ctypes.util
    import os
    import subprocess
    import sys

    libm = ctypes.util.find_library("m")
    if libm is None:
        pytest.skip("no libm to load in place of liblgekf")
    env = dict(os.environ, LGEKF_LIBRARY=libm)
    run = subprocess.run(
        [sys.executable, "-c", "import lgekf"], env=env, capture_output=True, text=True,
    )
    assert run.returncode != 0
    assert "AbiMismatchError" in run.stderr and "has no lgekf_abi_version()" in run.stderr, run.stderr


def test_filter_reinitialises_itself_after_a_long_total_occlusion(arm):
    z = arm.marker_positions(Q_TRUE)
    hidden = np.full_like(z, np.nan)
    with lgekf.Filter(arm, marker_std=1e-3) as f:
        for _ in range(50):
            f.predict(0.01)
            f.update_markers(z)
        for _ in range(150):  # 1.5 s with no marker seen
            f.predict(0.01)
            assert f.update_markers(hidden) == 0
        f.predict(0.01)
        f.update_markers(z)
        assert f.reinitialized and f.reinit_count == 1
        np.testing.assert_allclose(f.predicted_markers(), z, atol=1e-3)
        assert lgekf.Status.NUMERICAL_FAILURE == 16


def test_calibration_fits_a_longer_arm_and_saves_as_urdf_and_layout(arm):
    subject = lgekf.Model.from_urdf_string(ARM_URDF.replace('xyz="0 0 -0.3"', 'xyz="0.01 0 -0.33"'), ARM_LAYOUT)
    rng = np.random.default_rng(4)
    frames = np.stack(
        [subject.marker_positions(np.r_[rng.uniform(-0.5, 0.5, 3), rng.uniform(0.2, 1.2)]) for _ in range(12)]
    )
    cal, report = arm.calibrate(frames)
    assert report.frames_used == 12 and report.mean_before > 5e-3 and report.mean_after < 1e-4
    back = lgekf.Model.from_urdf_string(cal.to_urdf(), cal.layout_json())
    q = np.array([0.1, -0.2, 0.3, 0.7])
    assert np.allclose(back.marker_positions(q), cal.marker_positions(q), atol=1e-12)
    with pytest.raises(LgekfError) as e:
        arm.calibrate(np.zeros(17))
    assert e.value.status == Status.SIZE_MISMATCH
