"""Small rotation helpers (numpy only). Rotations are 3x3 matrices ``R_a_b`` mapping b to a."""

from __future__ import annotations

import math

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, radians) of ``R``; inverse of the exponential map."""
    cos_t = max(-1.0, min(1.0, (float(np.trace(R)) - 1.0) / 2.0))
    theta = math.acos(cos_t)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-9:
        return 0.5 * w
    if math.pi - theta < 1e-6:
        # Near pi: axis from the diagonal of (R + I) / 2.
        M = (R + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(M), 0.0, None))
        k = int(np.argmax(axis))
        axis = M[:, k] / axis[k]
        return axis / np.linalg.norm(axis) * theta
    return w * (theta / (2.0 * math.sin(theta)))


def orientation_error(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector, in the base frame, that turns ``R`` into ``R_ref``."""
    return log_so3(R_ref @ R.T)
