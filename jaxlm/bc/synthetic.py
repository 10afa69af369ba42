"""Synthetic lightmap-like images for BC tests and benchmarks (until real bakes exist).

Lighting: smooth HDR gradients (0..~100) with soft colour shifts, dark areas near 1e-3, and
hard shadow edges crossing some blocks. Directions: smoothly varying unit vectors.
"""

from __future__ import annotations

import numpy as np


def _smooth_field(rng: np.random.Generator, h: int, w: int, waves: int = 6,
                  min_period: float = 48.0) -> np.ndarray:
    """Sum of random sinusoids with periods ≥ min_period texels, float64 (h, w), about [-1, 1]."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    field = np.zeros((h, w))
    for _ in range(waves):
        fx, fy = rng.uniform(-1, 1, 2) / min_period
        field += np.sin(2 * np.pi * (fx * x + fy * y) + rng.uniform(0, 2 * np.pi))
    return field / np.sqrt(waves)


def lighting_image(h: int, w: int, *, seed: int = 0) -> np.ndarray:
    """Lightmap-like RGB irradiance, float32 (h, w, 3), values in about [1e-4, 100]."""
    rng = np.random.default_rng(seed)
    log_level = 1.5 * _smooth_field(rng, h, w) - 0.5            # log10 brightness
    shadow = _smooth_field(rng, h, w, waves=3) > 0.3              # hard-edged shadows
    log_level = np.where(shadow, log_level - 2.0, log_level)
    tint = 1.0 + 0.25 * np.stack([_smooth_field(rng, h, w, 3) for _ in range(3)], -1)
    image = 10.0 ** log_level[..., None] * tint
    return np.clip(image, 0.0, 100.0).astype(np.float32)


def direction_image(h: int, w: int, *, seed: int = 0) -> np.ndarray:
    """Smoothly varying unit vectors, float32 (h, w, 3), components in [-1, 1]."""
    rng = np.random.default_rng(seed)
    v = np.stack([_smooth_field(rng, h, w, 4, min_period=96.0) for _ in range(3)], -1)
    v[..., 2] += 0.8                                               # mostly toward +z, like lights above
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def hdr_scene_image(h: int, w: int, *, seed: int = 0) -> np.ndarray:
    """An HDR photograph-like scene, float32 (h, w, 3), values in about [0.05, 3e4].

    A blue sky brightening toward the horizon with textured clouds, a sun disk (~3e4) with a
    glow, and below the horizon a textured ground lit by that sun, crossed by hard-edged
    shadows of poles and boxes (lit 20× the shadowed), plus a few specular
    highlights: the hard edges and highlights mode 11 alone handles poorly.
    """
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    v, u = y / h, x / w
    horizon = 0.45 + 0.05 * np.sin(2 * np.pi * u * rng.uniform(1, 3))
    sky = np.stack([0.25 + 0.9 * v, 0.45 + 0.8 * v, 1.0 + 0.4 * v], -1) * 2.0
    clouds = np.clip(_smooth_field(rng, h, w, 12, min_period=40.0), 0, None)
    sky = sky * (1 - 0.6 * clouds[..., None]) + 4.0 * clouds[..., None]
    su, sv = rng.uniform(0.2, 0.8), rng.uniform(0.1, 0.3)
    r = np.hypot((u - su) * w, (v - sv) * h) / min(h, w)
    sky += np.where(r < 0.02, 3e4, 0.0)[..., None] + (40.0 * np.exp(-r / 0.05))[..., None]
    texture = np.exp(0.4 * _smooth_field(rng, h, w, 16, min_period=6.0))
    albedo = np.stack([0.45, 0.35, 0.25] + rng.uniform(-0.1, 0.1, 3), -1) * texture[..., None]
    lit = np.ones((h, w), bool)
    for _ in range(4):   # shadows: slanted poles and axis-aligned boxes, hard-edged
        cu, width = rng.uniform(0, 1), rng.uniform(0.01, 0.06)
        slope = rng.uniform(-1.5, 1.5)
        lit &= np.abs(u - cu - slope * (v - horizon)) > width
        bu, bv, bw, bh = rng.uniform(0, 1), rng.uniform(0.5, 1), *rng.uniform(0.03, 0.15, 2)
        lit &= ~((np.abs(u - bu) < bw) & (np.abs(v - bv) < bh))
    ground = albedo * np.where(lit, 8.0, 0.4)[..., None]
    for _ in range(8):   # specular glints
        gu, gv = rng.uniform(0, 1), rng.uniform(0.5, 1)
        ground += (2e3 * np.exp(-np.hypot((u - gu) * w, (v - gv) * h) ** 2 / 2.0))[..., None]
    image = np.where((v < horizon)[..., None], sky, ground)
    return np.clip(image, 1e-3, 6e4).astype(np.float32)


def sky_image(h: int, w: int, *, seed: int = 0) -> np.ndarray:
    """A clear HDR sky, float32 (h, w, 3), values in about [0.2, 5e4]: a smooth gradient
    from a pale horizon to a deep blue zenith, a small sun (~5e4, a few texels across, with
    a steep halo), a few point-like lamps or stars (1e2-1e4, 1-2 texels) and a dim smooth
    ground: smooth areas where mode 11-13's precision matters, and isolated tiny highlights
    that only two-region modes can place."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    v, u = y / h, x / w
    horizon = 0.7 + 0.03 * np.sin(2 * np.pi * u * rng.uniform(0.5, 1.5))
    height = np.clip((horizon - v) / horizon, 0, 1)             # 1 at the zenith, 0 at the horizon
    zenith, pale = np.array([0.15, 0.3, 0.9]), np.array([1.2, 1.3, 1.4])
    sky = (pale + (zenith - pale) * np.sqrt(height)[..., None]) * 3.0
    su, sv = rng.uniform(0.2, 0.8), rng.uniform(0.2, 0.5)
    r = np.hypot((u - su) * w, (v - sv) * h)                     # texels from the sun's centre
    sky += (np.where(r < 2.5, 5e4, 0.0) + 2e3 * np.exp(-r / 1.5) + 20 * np.exp(-r / 12))[..., None]
    for _ in range(12):   # point sources of 1-2 texels, tinted
        pu, pv = rng.uniform(0, 1), rng.uniform(0, 0.68)
        glow = np.exp(-np.hypot((u - pu) * w, (v - pv) * h) ** 2 / rng.uniform(0.3, 1.0))
        sky += 10 ** rng.uniform(2, 4) * glow[..., None] * rng.uniform(0.6, 1.0, 3)
    ground = np.array([0.08, 0.07, 0.05]) * (1 + 2 * (v - horizon))[..., None] * 4.0
    image = np.where((v < horizon)[..., None], sky, ground)
    return np.clip(image, 1e-3, 6e4).astype(np.float32)
