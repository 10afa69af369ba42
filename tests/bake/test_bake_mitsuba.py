"""The baker against Mitsuba 3 at the baker's own sample points (issue 2, section E).

Median relative error of every b_k and RGB channel, per config: <= 1% for direct light from
delta lights, <= 5% with sky, area light or one bounce (cases in jaxlm.reference.cases). Texels
where the reference is ~0 are left out of the relative errors; there the baker must be ~0 too.
Beyond the issue's medians, the mean ratio over all texels must be within 1%: a bias of a few
percent hides under a 5% median but not there.
`pytest -m mitsuba -s tests/bake/test_bake_mitsuba.py` prints the error tables;
`python -m benchmarks.bake_vs_mitsuba` prints them for more texels.
"""

import numpy as np
import pytest

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import map_columns
from jaxlm.reference import mitsuba as mitsuba_ref
from jaxlm.reference.cases import CASES, bake_case, evaluate, subset

pytestmark = pytest.mark.mitsuba

if reason := mitsuba_ref.unavailable():
    pytest.skip(reason, allow_module_level=True)

DARK_LIT_TOL = 0.005  # fraction of the reference's dark texels where the baker is lit
BIAS_TOL = 0.01      # |Σ baker / Σ reference - 1|: noise averages out over the texels, bias does not


@pytest.fixture(scope="module")
def baked_cases():
    """Bake each case at most once per module run."""
    cache: dict = {}

    def get(name: str) -> Baked:
        if name not in cache:
            cache[name] = bake_case(name)
        return cache[name]

    return get


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if c.slow else n
                                  for n, c in CASES.items()])
def test_basis_irradiance_matches_mitsuba(baked_cases, name):
    requires = CASES[name].requires
    if requires is not None and not requires.is_file():
        pytest.skip(f"{requires} not present")
    baked = baked_cases(name)
    case = CASES[name]
    idx = subset(len(baked), case.max_texels)
    for config, r in evaluate(baked, idx, case.ref_spp).items():
        print(r.comparison.table(f"{name} {config} ({len(idx)} of {len(baked)} texels)"))
        if not np.any(r.reference > 0):           # a config with no light (cornell-delta hq)
            assert not np.any(r.baker), f"{name} {config}: the reference is black, the baker is not"
            continue
        worst = r.comparison.worst()
        assert worst <= case.tol, f"{name} {config}: median relative error {worst:.3%} > {case.tol:.0%}"
        bias = np.nanmax(np.abs(r.comparison.mean_ratio - 1))
        assert bias <= BIAS_TOL, f"{name} {config}: mean ratio off by {bias:.3%} > {BIAS_TOL:.0%}"
        dark = r.comparison.dark_lit.max()
        assert dark <= DARK_LIT_TOL, (
            f"{name} {config}: baker lit (> 1% of the mean) at {dark:.2%} of the texels where Mitsuba is dark")


@pytest.mark.parametrize("name", ["yard-delta", "cornell-delta"])
def test_delta_bake_is_exact_per_texel(baked_cases, name):
    """Delta lights have no noise on either side: nearly every value agrees to 1e-3."""
    baked = baked_cases(name)
    idx = subset(len(baked), CASES[name].max_texels)
    for config, r in evaluate(baked, idx, spp=2).items():
        close = np.isclose(r.baker, r.reference, rtol=1e-3, atol=1e-5 * r.reference.max())
        assert close.mean() >= 0.98, f"{config}: only {close.mean():.1%} of the values agree to 1e-3"


@pytest.mark.parametrize("name", ["yard-delta", "cornell-delta"])
def test_dominant_light_matches_mitsuba(baked_cases, name):
    """dom (irradiance at n of the strongest light) and dir (toward it) of delta-light bakes:
    nearly every texel agrees to 1e-3 (dom) and 1e-4 (dir), the rest are near-ties or F1's
    corner texels; dir is 0 exactly where no light reaches."""
    baked = baked_cases(name)
    idx = subset(len(baked), CASES[name].max_texels)
    for config in ("hq", "lq"):
        dom, direction = mitsuba_ref.reference_dominant(baked, config, idx)
        texels = baked.texels[idx].astype(np.float64)
        got_dir, got_dom = texels[:, map_columns(config, "dir")], texels[:, map_columns(config, "dom")]
        scale = max(dom.max(), 1e-30)
        dom_ok = np.all(np.isclose(got_dom, dom, rtol=1e-3, atol=1e-5 * scale), axis=1)
        dir_ok = np.all(np.abs(got_dir - direction) <= 1e-4, axis=1)
        assert dom_ok.mean() >= 0.98 and dir_ok.mean() >= 0.98, (
            f"{name} {config}: dom agrees at {dom_ok.mean():.1%}, dir at {dir_ok.mean():.1%} of the texels")
        print(f"{name} {config}: dom agrees at {dom_ok.mean():.2%}, dir at {dir_ok.mean():.2%} of {len(idx)} texels")
        unlit = ~np.any(dom > 0, axis=1)
        assert unlit.any() and np.mean(np.all(got_dir[unlit] == 0, axis=1)) >= 0.98
