"""Lightmap-like synthetic texels for tests and for the benchmark's extra row.

Texels of flat rectangular charts lit by two point lights (the second one in hq only) with
1/r^2 falloff, a constant sky term per chart and rectangular shadows: piecewise smooth, with
many identical texels in shadow, like a direct-light bake. Not a substitute for real bakes.
"""

from __future__ import annotations

import numpy as np

from jaxlm.contracts.channels import CONFIGS, N_CHANNELS, config_columns

_BASIS = np.array([[np.sqrt(2 / 3), 0.0, 1 / np.sqrt(3)],
                   [-1 / np.sqrt(6), 1 / np.sqrt(2), 1 / np.sqrt(3)],
                   [-1 / np.sqrt(6), -1 / np.sqrt(2), 1 / np.sqrt(3)]])  # RNM basis, tangent space


def lightmap_texels(n: int, *, seed: int = 0, chart_texels: int = 4096) -> np.ndarray:
    """float32 (n, 30) texels in CHANNELS order from ceil(n / chart_texels) random charts."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, N_CHANNELS), np.float32)
    lights = rng.uniform(-4, 4, (2, 3)) + [0, 0, 6]
    power = np.array([[30.0, 24.0, 18.0], [8.0, 10.0, 14.0]])
    for start in range(0, n, chart_texels):
        m = min(chart_texels, n - start)
        side = int(np.ceil(np.sqrt(m)))
        uv = np.stack(np.divmod(np.arange(m), side), axis=1) / side  # (m, 2) in [0, 1)
        origin = rng.uniform(-3, 3, 3)
        frame = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        size = rng.uniform(0.5, 3.0)
        pos = origin + size * (uv[:, :1] * frame[0] + uv[:, 1:] * frame[1])
        normal = frame[2] if frame[2, 2] > 0 else -frame[2]
        basis = _BASIS @ np.stack([frame[0], frame[1], normal])  # (3, 3) world-space b_k
        shadow = np.zeros((m, 2), bool)
        for li in range(2):
            lo = rng.uniform(0, 1, 2)
            shadow[:, li] = ((uv >= lo) & (uv <= lo + rng.uniform(0.1, 0.6, 2))).all(axis=1)
        sky = rng.uniform(0.0, 0.3) * rng.uniform(0.5, 1.0, 3)
        for ci, n_lights in enumerate((2, 1)):  # hq: both lights, lq: the first
            irr = np.zeros((m, n_lights, 3))
            dirs = np.zeros((m, n_lights, 3))
            for li in range(n_lights):
                to = lights[li] - pos
                dist = np.linalg.norm(to, axis=1, keepdims=True)
                dirs[:, li] = to / dist
                cos = np.clip(dirs[:, li] @ normal, 0, None)[:, None]
                irr[:, li] = power[li] * cos / dist**2 * ~shadow[:, li:li + 1]
            strongest = irr.sum(-1).argmax(axis=1)
            dom = irr[np.arange(m), strongest]
            lit = dom.sum(1, keepdims=True) > 0
            direction = dirs[np.arange(m), strongest] * lit
            b = [sky + (irr * np.clip(dirs @ bk, 0, None)[..., None]).sum(1) for bk in basis]
            cols = np.concatenate([direction, dom] + b, axis=1)
            out[start:start + m, config_columns(CONFIGS[ci])] = cols
    return out
