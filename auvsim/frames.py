"""Rotations between the vehicle's body frame and the world frame.

The one home of auvsim's quaternion maths. Quaternions are MuJoCo's ``(w, x, y, z)``,
body to world; the heading (yaw) is the angle of the body x axis about world z, from
world +x. MuJoCo's ``mju_quat2Mat`` gives the same matrix only up to rounding (it does
not normalise and sums the squares in another order), and flights stay bit-identical,
so these are plain numpy with the controller's long-standing arithmetic. (The
hydrodynamics hot loop keeps its own scalar rotation.)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["mat_to_yaw", "quat_to_mat", "quat_to_yaw", "yaw_to_quat"]


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrix (3, 3) of a quaternion ``(w, x, y, z)``, normalised first."""
    w, x, y, z = (q / np.linalg.norm(q)).tolist()  # floats: the same products, faster
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def mat_to_yaw(R: np.ndarray) -> float:
    """Heading (rad, in [-pi, pi]) of a body-to-world rotation matrix (3, 3)."""
    return math.atan2(R[1, 0], R[0, 0])


def quat_to_yaw(q: np.ndarray) -> float:
    """Heading (rad, in [-pi, pi]) of a quaternion ``(w, x, y, z)``."""
    return mat_to_yaw(quat_to_mat(np.asarray(q, dtype=float)))


def yaw_to_quat(yaw: float) -> list[float]:
    """The quaternion ``[w, x, y, z]`` of a level attitude with heading ``yaw`` (rad)."""
    return [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]
