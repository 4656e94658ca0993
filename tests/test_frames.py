"""auvsim.frames: quaternion, rotation matrix and heading (properties over random attitudes)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from auvsim.frames import mat_to_yaw, quat_to_mat, quat_to_yaw, yaw_to_quat

_coord = st.floats(-1.0, 1.0, allow_nan=False)
quaternions = st.tuples(_coord, _coord, _coord, _coord).map(np.array).filter(
    lambda q: np.linalg.norm(q) > 1e-3)
angles = st.floats(-math.pi, math.pi, allow_nan=False)


def _same_angle(a: float, b: float, tol: float = 1e-12) -> bool:
    return abs(math.remainder(a - b, 2.0 * math.pi)) <= tol


@settings(deadline=None, max_examples=200)
@given(quaternions)
def test_quat_to_mat_is_the_rotation_mujoco_computes(q):
    """Orthonormal with det +1, blind to the quaternion's scale and sign, and MuJoCo's
    matrix of the unit quaternion up to rounding."""
    R = quat_to_mat(q)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(quat_to_mat(-3.0 * q), R, atol=1e-12)
    ref = np.empty(9)
    mujoco.mju_quat2Mat(ref, q / np.linalg.norm(q))
    assert np.allclose(R.ravel(), ref, atol=1e-12)


@settings(deadline=None, max_examples=200)
@given(angles, angles)
def test_headings_round_trip_and_add(a, b):
    """yaw -> quaternion -> yaw is the identity; two turns about z add up."""
    assert _same_angle(quat_to_yaw(np.array(yaw_to_quat(a))), a)
    Ra, Rb = (quat_to_mat(np.array(yaw_to_quat(x))) for x in (a, b))
    assert _same_angle(mat_to_yaw(Ra @ Rb), a + b)
    assert quat_to_mat(np.array(yaw_to_quat(a)))[2] == pytest.approx([0, 0, 1], abs=1e-15)


@settings(deadline=None, max_examples=200)
@given(quaternions, angles)
def test_heading_is_the_body_x_axis_and_ignores_roll(q, roll):
    """The heading is the direction of body x in the horizontal plane, so a roll about
    body x leaves it unchanged."""
    u = q / np.linalg.norm(q)
    x_world = np.empty(3)
    mujoco.mju_rotVecQuat(x_world, np.array([1.0, 0.0, 0.0]), u)
    assume(math.hypot(x_world[0], x_world[1]) > 1e-3)  # body x not vertical: defined
    assert _same_angle(quat_to_yaw(q), math.atan2(x_world[1], x_world[0]), tol=1e-9)
    rolled = np.empty(4)
    mujoco.mju_mulQuat(rolled, u,
                       np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]))
    assert _same_angle(quat_to_yaw(rolled), quat_to_yaw(q), tol=1e-9)


def _numpy_scalar_mat(q: np.ndarray) -> np.ndarray:
    """The long-standing formula on numpy scalars (the reference of the float fast path)."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@settings(deadline=None, max_examples=300)
@given(quaternions, st.floats(1e-3, 1e3))
def test_the_float_fast_path_is_the_numpy_formula_bit_for_bit(q, scale):
    """quat_to_mat on plain floats (the dot product and square root of np.linalg.norm)
    and quat_to_yaw from two entries give exactly the numpy-scalar formula and
    ``mat_to_yaw`` of it, also for an unnormalised or strided quaternion and the
    controller state's heading; the navigation estimate relies on this."""
    from auvsim.control import VehicleState

    q = scale * np.asarray(q, dtype=float)
    ref = _numpy_scalar_mat(q)
    assert quat_to_mat(q).tobytes() == ref.tobytes()
    assert quat_to_yaw(q) == mat_to_yaw(ref)
    strided = np.repeat(q, 2)[::2]
    assert quat_to_mat(strided).tobytes() == ref.tobytes()
    assert quat_to_yaw(list(q)) == mat_to_yaw(ref)
    state = VehicleState(np.zeros(3), q, np.zeros(3), np.zeros(3))
    assert state.yaw == quat_to_yaw(q)
