"""4x4 affine transforms of scene space (row-major, column vectors: p' = T p), to build the
built-in scenes and Mitsuba's primitive shapes."""

from __future__ import annotations

import math

import numpy as np


def translate(x: float, y: float, z: float) -> np.ndarray:
    """(4, 4) float64: move by (x, y, z)."""
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def rotate(axis: str, degrees: float) -> np.ndarray:
    """(4, 4) float64: turn by `degrees` about axis "x", "y" or "z" (right-handed)."""
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m = np.eye(4)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def scale(x: float, y: float, z: float) -> np.ndarray:
    """(4, 4) float64: scale each axis."""
    return np.diag([x, y, z, 1.0])
