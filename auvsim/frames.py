"""Rotations between the vehicle's body frame and the world frame.

The one home of auvsim's quaternion maths. Quaternions are MuJoCo's ``(w, x, y, z)``,
body to world; the heading (yaw) is the angle of the body x axis about world z, from
world +x. MuJoCo's ``mju_quat2Mat`` gives the same matrix only up to rounding (it does
not normalise and sums the squares in another order), and flights stay bit-identical,
so these keep the controller's long-standing arithmetic: numpy's norm (the same dot
product and square root), then the matrix entries in plain floats, the same operations
in the same order as on numpy scalars. (The hydrodynamics hot loop keeps its own scalar
rotation.)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["mat_to_yaw", "quat_to_mat", "quat_to_yaw", "yaw_to_quat"]


def _unit_wxyz(q: np.ndarray) -> tuple[float, float, float, float] | None:
    """``q / np.linalg.norm(q)`` as four floats, for a float64 array of 4 numbers (None
    for a zero quaternion, which numpy turns into NaNs with a warning).

    ``np.linalg.norm`` of a real vector is ``sqrt(x.dot(x))`` of ``x.ravel(order="K")``;
    the same dot product and a correctly rounded square root give the same bits without
    the function's overhead, and each quotient is the same IEEE division as numpy's.
    """
    x = q.ravel(order="K")
    n = math.sqrt(float(x.dot(x)))
    if n == 0.0:
        return None
    w, a, b, c = x.tolist()
    return w / n, a / n, b / n, c / n


def _is_wxyz(q: object) -> bool:
    return type(q) is np.ndarray and q.shape == (4,) and q.dtype == np.float64


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrix (3, 3) of a quaternion ``(w, x, y, z)``, normalised first."""
    u = _unit_wxyz(q) if _is_wxyz(q) else None
    if u is not None:
        w, x, y, z = u  # plain floats: the same operations, the same bits
    else:
        w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]).reshape(3, 3)


def mat_to_yaw(R: np.ndarray) -> float:
    """Heading (rad, in [-pi, pi]) of a body-to-world rotation matrix (3, 3)."""
    return math.atan2(R[1, 0], R[0, 0])


def quat_to_yaw(q: np.ndarray) -> float:
    """Heading (rad, in [-pi, pi]) of a quaternion ``(w, x, y, z)``.

    ``mat_to_yaw(quat_to_mat(q))`` to the bit, from the two matrix entries it reads.
    """
    a = np.asarray(q, dtype=float)
    u = _unit_wxyz(a) if _is_wxyz(a) else None
    if u is None:
        return mat_to_yaw(quat_to_mat(a))
    w, x, y, z = u
    return math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def yaw_to_quat(yaw: float) -> list[float]:
    """The quaternion ``[w, x, y, z]`` of a level attitude with heading ``yaw`` (rad)."""
    return [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]
