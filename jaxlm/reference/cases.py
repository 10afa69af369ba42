"""The scenes on which the baker is compared with Mitsuba 3, and the comparison itself.

Shared by tests/bake/test_bake_mitsuba.py and benchmarks/bake_vs_mitsuba.py. Every case bakes
with the denoiser off: it checks the estimator; the denoised bake's bias is issue 6's test.
The scenes are the repository's (jaxlm.reference.scenes) and the shared level beside it; a case
that needs a file outside the repository names it (`Case.requires`).
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS
from jaxlm.reference import mitsuba
from jaxlm.reference.scenes import MONASTERY_SCENE, SHARED_LEVEL, YARD_SCENE

DELTA_TOL, SAMPLED_TOL = 0.01, 0.05       # issue 2, section E
SKY = {"type": "sky", "radiance": [0.3, 0.4, 0.6]}
SAMPLED = {"samples": 1024, "denoise": False}


def cornell(**bake) -> tuple[dict, Path]:
    """The built-in `cornell` scene dict (lamp hq+lq, point light lq only)."""
    from jaxlm.baker.builtin import cornell_dict

    d = cornell_dict()
    d["bake"].update(bake)
    return d, Path(".")


def cornell_delta(**bake) -> tuple[dict, Path]:
    """The Cornell box lit by its lq point light only: the lamp is off (radiance 0) but still a
    surface, so hq is black."""
    d, base = cornell(**bake)
    d["lights"][0]["radiance"] = [0.0, 0.0, 0.0]
    return d, base


def yard(extra_lights=(), **bake) -> tuple[dict, Path]:
    """tests/data/mitsuba_yard.json: ground, two boxes, an OBJ wedge; a sun, a point light in
    both configs and one in lq only."""
    d = json.loads(YARD_SCENE.read_text())
    d["lights"] += list(extra_lights)
    d["bake"].update(bake)
    return d, YARD_SCENE.parent


def monastery(**bake) -> tuple[dict, Path]:
    """benchmarks/scenes/monastery.json: the shared 125k-triangle level, a sun and three
    point lights (one lq only)."""
    d = json.loads(MONASTERY_SCENE.read_text())
    d["bake"].update(bake)
    return d, MONASTERY_SCENE.parent


@dataclass(frozen=True)
class Case:
    scene: Callable[[], tuple[dict, Path]]
    tol: float
    slow: bool = False
    requires: Path | None = None      # a file outside the repository the case needs
    ref_spp: int = 1024               # reference samples per texel and effect
    max_texels: int = 1500            # texels compared (a seeded subset)


CASES = {
    "cornell-delta": Case(lambda: cornell_delta(resolution=64, bounces=0, denoise=False), DELTA_TOL),
    "yard-delta": Case(lambda: yard(resolution=64, bounces=0, denoise=False), DELTA_TOL),
    # Mitsuba's path tracer picks one emitter per next-event sample: its indirect light needs
    # 4x the samples of the baker's (NEE to every emitter) to be as quiet.
    "cornell-area-bounce": Case(lambda: cornell(resolution=48, bounces=1, **SAMPLED), SAMPLED_TOL,
                                ref_spp=4096, max_texels=300),
    "yard-sky": Case(lambda: yard([SKY], resolution=48, bounces=0, **SAMPLED), SAMPLED_TOL),
    "cornell-area": Case(lambda: cornell(resolution=48, bounces=0, **SAMPLED), SAMPLED_TOL, slow=True),
    "yard-sky-bounce": Case(lambda: yard([SKY], resolution=48, bounces=1, **SAMPLED), SAMPLED_TOL,
                            slow=True, ref_spp=4096),
    "monastery-delta": Case(lambda: monastery(resolution=512, bounces=0, denoise=False), DELTA_TOL,
                            slow=True, requires=SHARED_LEVEL),
}


def bake_case(name: str, **bake) -> Baked:
    """Bake case `name` (bake settings overridden by `bake`)."""
    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.scene import scene_from_dict

    d, base = CASES[name].scene()
    d = copy.deepcopy(d)
    d["bake"].update(bake)
    return bake_scene(scene_from_dict(d, base), progress=False, log=None).baked()


def subset(n: int, size: int, seed: int = 0) -> np.ndarray:
    """A seeded, sorted subset of range(n) of at most `size` texels."""
    if n <= size:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size, replace=False))


@dataclass
class ConfigResult:
    comparison: mitsuba.Comparison
    baker: np.ndarray          # (n, 3, 3) float64
    reference: np.ndarray      # (n, 3, 3) float64
    seconds: float             # reference time


def evaluate(baked: Baked, idx: np.ndarray, spp: int, seed: int = 1) -> dict[str, ConfigResult]:
    """Per config: the baker's b_k at texels `idx` against Mitsuba's."""
    out = {}
    for config in CONFIGS:
        start = time.perf_counter()
        ref = mitsuba.reference_irradiance(baked, config, idx, spp=spp, seed=seed)
        seconds = time.perf_counter() - start
        got = mitsuba.baked_basis(baked.texels[idx], config)
        out[config] = ConfigResult(mitsuba.compare(got, ref), got, ref, seconds)
    return out
