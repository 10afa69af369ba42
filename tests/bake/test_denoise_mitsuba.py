"""The default, denoised bake against Mitsuba 3 on small curved objects (issue 15).

jaxlm.reference.cases' curved scene (a sphere, a capsule, a torus and a cylinder on a floor
between two walls; sun, point light and sky; one bounce; resolution 80) and its cluttered scene
(a lumpy duck, a toy brick, a ball and a pebble close to the walls and to each other: contact
shadows, sky occlusion in the corner; low sun, point light, sky; one bounce; resolution 96)
baked as a user would, with the denoiser on, at 64 and 1,024 samples per texel. Per-basis irradiance over every lit entry of
200 seeded texels anywhere and 200 on the objects against Mitsuba at 4,096 samples (the
reference's own noise is part of the error): on each set the median and 90th percentile
relative error and the bias Σ baker / Σ Mitsuba - 1 must meet the issue's goals. Before noise guidance the denoiser moved texels on such objects by
50-100%: the p90 bound is what catches that. `pytest -s` prints the figures.
"""

import numpy as np
import pytest

from jaxlm.reference import mitsuba as mitsuba_ref
from jaxlm.reference.cases import CASES, bake_case, error_stats, subset

pytestmark = pytest.mark.mitsuba

if reason := mitsuba_ref.unavailable():
    pytest.skip(reason, allow_module_level=True)

# (case, texel set) -> (median, p90, |bias|): the goals for the case's samples per
# texel. Measured (median / p90 / bias, anywhere; on the objects): curved-64 2.59% / 14.9% /
# +0.18%; 4.22% / 18.2% / +0.19%. curved-1024 1.06% / 5.6% / -0.02%; 1.65% / 6.9% / +0.05%.
# cluttered-64 1.02% / 9.2% / +0.03%; 3.18% / 18.6% / +0.20% (raw: 4.67% / 19.4%).
# cluttered-1024 0.63% / 3.3% / +0.06%; 1.21% / 5.6% / -0.01%. The reference's own noise moves
# these by ~0.5%; before this (OIDN first, per-texel noise) cluttered-64 on the objects was
# 3.60% / 21.6%, and before noise guidance 4.26% / 25.8%.
GOALS = {64: (0.05, 0.20, 0.01), 1024: (0.03, 0.15, 0.005)}
OBJECT_FACES = 6      # faces before this are the floor and the walls (two triangles each)


@pytest.mark.parametrize("name", ["curved-64", pytest.param("curved-1024", marks=pytest.mark.slow),
                                  pytest.param("cluttered-64", marks=pytest.mark.slow),
                                  pytest.param("cluttered-1024", marks=pytest.mark.slow)])
def test_denoised_small_objects_match_mitsuba(name):
    baked = bake_case(name)
    half = CASES[name].max_texels // 2
    on_objects = np.flatnonzero(baked.face >= OBJECT_FACES)
    sets = {"anywhere": subset(len(baked), half), "on the objects": on_objects[subset(len(on_objects), half)]}
    idx, where = np.unique(np.concatenate(list(sets.values())), return_inverse=True)
    # hq and lq hold the same lights here: one config is the whole comparison
    ref = mitsuba_ref.reference_irradiance(baked, "hq", idx, spp=CASES[name].ref_spp, seed=1)
    ours = mitsuba_ref.baked_basis(baked.texels[idx], "hq")
    rows = np.split(where, [half])
    for label, r in zip(sets, rows):
        median, p90, bias = error_stats(ours[r], ref[r])
        print(f"{name} {label}: median {median:.2%}, p90 {p90:.2%}, bias {bias:+.2%} ({len(r)} texels)")
        goal_median, goal_p90, goal_bias = GOALS[int(name.split("-")[1])]
        assert median <= goal_median and p90 <= goal_p90 and abs(bias) <= goal_bias, (label, median, p90, bias)
    dark = mitsuba_ref.compare(ours, ref).dark_lit.max()
    assert dark <= 0.005, f"lit at {dark:.2%} of the texels where Mitsuba is dark"
