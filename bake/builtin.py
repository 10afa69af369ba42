"""The built-in scenes, as scene dicts in the scene-file format (jaxlm.baker.scene).

`cornell` is Mitsuba 3's cornell_box(), rebuilt from its published numbers
(mitsuba/python/util.py).
"""

from __future__ import annotations

import numpy as np

from jaxlm.baker.transforms import rotate, scale, translate

_WHITE = [0.885809, 0.698859, 0.666422]
_GREEN = [0.105421, 0.37798, 0.076425]
_RED = [0.570068, 0.0430135, 0.0443706]


def cornell_dict() -> dict:
    """The built-in scene `cornell` as a scene dict (JSON-serializable).

    Mitsuba 3's `cornell_box()`: five white/green/red walls (rectangles), a small and a large
    box (cubes), the ceiling lamp as a rect light of radiance (18.387, 13.9873, 6.75357)
    facing down (-y) with the white albedo, plus an lq-only point light so that hq and lq
    differ. Bake settings: 256^2, one bounce, 64 samples.
    """
    shapes = [
        ("rectangle", translate(0, -1, 0) @ rotate("x", -90), _WHITE),            # floor
        ("rectangle", translate(0, 1, 0) @ rotate("x", 90), _WHITE),              # ceiling
        ("rectangle", translate(0, 0, -1), _WHITE),                               # back
        ("rectangle", translate(1, 0, 0) @ rotate("y", -90), _GREEN),             # green wall
        ("rectangle", translate(-1, 0, 0) @ rotate("y", 90), _RED),               # red wall
        ("cube", translate(0.335, -0.7, 0.38) @ rotate("y", -17) @ scale(0.3, 0.3, 0.3), _WHITE),
        ("cube", translate(-0.33, -0.4, -0.28) @ rotate("y", 18.25) @ scale(0.3, 0.61, 0.3), _WHITE),
    ]
    lamp = translate(0, 0.99, 0.01) @ rotate("x", 90) @ scale(0.23, 0.19, 0.19)
    return {
        "meshes": [{"shape": s, "transform": np.round(t, 9).tolist(), "albedo": a} for s, t, a in shapes],
        "lights": [
            {"type": "rect", "transform": np.round(lamp, 9).tolist(), "radiance": [18.387, 13.9873, 6.75357],
             "albedo": _WHITE},
            {"type": "point", "position": [0.0, 0.5, 0.6], "intensity": [2.0, 2.0, 2.0], "configs": ["lq"]},
        ],
        "bake": {"resolution": 256, "bounces": 1, "samples": 64, "seed": 0, "denoise": True},
    }


# name -> the scene dict (a fresh one per call, so callers may edit it)
BUILTIN_SCENES = {"cornell": cornell_dict}
