"""Texture filtering taps as a GPU computes them (float32): bilinear (four taps around
uv·size − 0.5, weights from its fraction) or nearest (floor(uv·size)), clamped to an edge."""

from __future__ import annotations

import numpy as np

from jaxlm.contracts.errors import JaxlmError

FILTERS = ("bilinear", "nearest")


def check_filter(filter: str) -> None:
    """Raise JaxlmError unless `filter` is one of FILTERS."""
    if filter not in FILTERS:
        raise JaxlmError(f"filter {filter!r} is not one of {FILTERS}")


def filter_taps(uv: np.ndarray, size, clamp, filter: str = "bilinear"
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The taps of lightmap UVs uv (P, 2) in an atlas of size (W, H), clamped to [0, clamp − 1]:
    x, y int64 (P, K) and weights float32 (P, K); K = 4 for "bilinear" ((x0, y0), (x1, y0),
    (x0, y1), (x1, y1)), 1 for "nearest"."""
    check_filter(filter)
    p = np.asarray(uv, np.float32) * np.asarray(size, np.float32)
    hi = np.asarray(clamp, np.int64) - 1
    if filter == "nearest":
        x = np.clip(np.floor(p[:, :1]).astype(np.int64), 0, hi[0])
        y = np.clip(np.floor(p[:, 1:]).astype(np.int64), 0, hi[1])
        return x, y, np.ones(x.shape, np.float32)
    p = p - np.float32(0.5)
    base = np.floor(p)
    fx, fy = (p - base).T
    x0, y0 = base.astype(np.int64).T
    x = np.clip(np.stack([x0, x0 + 1, x0, x0 + 1], axis=1), 0, hi[0])
    y = np.clip(np.stack([y0, y0, y0 + 1, y0 + 1], axis=1), 0, hi[1])
    one = np.float32(1)
    weights = np.stack([(one - fx) * (one - fy), fx * (one - fy), (one - fx) * fy, fx * fy], axis=1)
    return x, y, weights


def blend(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_k weights[:, k] · values[:, k]: values float32 (P, K, ...), weights (P, K) → float32 (P, ...)."""
    out = np.zeros(values.shape[:1] + values.shape[2:], np.float32)
    for k in range(values.shape[1]):   # in tap order, as the shader adds them
        out += weights[:, k].reshape((-1,) + (1,) * (values.ndim - 2)) * values[:, k]
    return out
