"""jaxlm.baker.indirect: one-bounce light from a lit ceiling, escapes, determinism."""

import numpy as np
import pytest

from jaxlm.baker.lighting import compute_lighting
from jaxlm.baker.types import BakeSettings, Scene
from jaxlm.contracts.channels import CHANNELS
from lighting_scenes import RNM, grid_samples, make_scene, quad, sky, sun


def basis_values(texels, config="hq"):
    return np.stack([texels[:, [CHANNELS.index(f"{config}.b{k}.{c}") for c in "rgb"]]
                     for k in range(3)], axis=1)


def ceiling_scene(albedo, bounces, lights):
    """A 2 km x 2 km two-sided ceiling at z=1 over texels floating at z=0 (no floor)."""
    v, f = quad(1000.0)
    return Scene(vertices=v + [0, 0, 1], faces=f, albedo=np.tile(albedo, (len(f), 1)),
                 tex_uv=None, lights=tuple(lights),
                 settings=BakeSettings(bounces=bounces, samples=16, seed=3))


BOTH, LQ = ("hq", "lq"), ("lq",)


@pytest.mark.parametrize("suns", [[((0, 0, 1), 2.0, BOTH)],
                                  [((0, 0, 1), 1.0, BOTH), ((0.6, 0, 0.8), 1.25, BOTH)],
                                  [((0, 0, 1), 2.0, BOTH), ((0.6, 0, 0.8), 1.25, LQ)]],
                         ids=["one sun", "two suns", "two suns, one lq only"])
def test_one_bounce_off_a_lit_ceiling_matches_analytic(suns):
    # Suns shining up light the ceiling's underside with E = Σ E_i cos θ_i (2 in hq, and in lq
    # 2 or 3); it reflects ρE/π in every direction. The texels face up (the suns are behind
    # them: culled, no direct light), so each b_k is ρE/π · ∫_{n·ω>0} max(0, b_k·ω) dω =
    # ρE/π · π(1 + b_k·n)/2. With two suns each vertex traces one next-event ray per config at
    # most, toward one sun chosen by its share of the config's irradiance there (both configs
    # alike: one ray): unshadowed and grey, each choice weighs exactly the config's sum.
    albedo = np.array([0.5, 0.25, 0.8])
    lights = [sun(direction=d, irradiance=(e, e, e), configs=c) for d, e, c in suns]
    samples = grid_samples(6, extent=0.5)
    lighting = compute_lighting(ceiling_scene(albedo, 1, lights), samples, progress=False)
    assert lighting.culled["delta"] == len(samples.position) * len(suns)
    assert "delta" not in lighting.rays
    # no sky: every path ray is a closest-hit query, every hit (all but a few grazing ones) a
    # vertex with one next event (per config whose choice differs)
    path, nee = lighting.rays["indirect.path"], lighting.rays["indirect.nee"]
    configs_differ = len({c for _, _, c in suns}) > 1
    assert 0.95 * path < nee <= path * (2 if configs_differ else 1)
    assert configs_differ == (nee > 1.05 * path)
    for config in ("hq", "lq"):
        irradiance = sum(e * d[2] for d, e, c in suns if config in c)
        expected = (albedo * irradiance / np.pi)[None, :] * (np.pi * (1 + RNM[:, 2]) / 2)[:, None]
        got = basis_values(lighting.texels, config)
        # the finite ceiling (up to 0.06° below the horizon) misses ~1e-3 of the tilted b_k
        # lobes; a path escaping there costs its texel up to 3π/Σw of its value
        rel = np.abs(got / expected - 1)
        assert np.median(rel) < 2e-3 and rel.max() < 0.25
        assert abs(got.mean() / expected.mean() - 1) < 0.01
    got = basis_values(lighting.texels)
    assert np.allclose(lighting.texels[:, [CHANNELS.index(f"hq.dom.{c}") for c in "rgb"]], 0)
    # a second bounce finds nothing below the ceiling: same values, more rays
    two = compute_lighting(ceiling_scene(albedo, 2, lights), samples, progress=False)
    assert np.allclose(basis_values(two.texels), got, rtol=1e-6)
    assert two.rays["indirect.path"] > lighting.rays["indirect.path"]


def test_sky_over_an_open_plane_has_no_indirect_light():
    samples = grid_samples(6)
    lighting = compute_lighting(make_scene([sky()], bounces=2, samples=8), samples,
                                progress=False)
    direct = compute_lighting(make_scene([sky()], bounces=0, samples=8), samples,
                              progress=False)
    assert lighting.texels.tobytes() == direct.texels.tobytes()   # every first ray escapes
    n = len(samples.position) * 8
    assert 0.7 * n < lighting.rays["indirect.path"] <= n     # one ray per path: all escape
    assert "indirect.nee" not in lighting.rays


def test_occluder_reflects_light_onto_the_ground():
    samples = grid_samples(8, extent=0.4)
    lit = [sun(direction=(0, 0, 1), irradiance=(1, 1, 1)), sun()]
    black = compute_lighting(make_scene(lit, occluder=True, bounces=1, albedo=0.0, samples=8),
                             samples, progress=False)
    grey = compute_lighting(make_scene(lit, occluder=True, bounces=1, albedo=0.5, samples=8),
                            samples, progress=False)
    assert np.isfinite(grey.texels).all()
    assert black.stochastic is not None and not black.stochastic.any()
    assert (basis_values(grey.stochastic) > 0).any()
    assert (basis_values(grey.stochastic) >= 0).all()
    again = compute_lighting(make_scene(lit, occluder=True, bounces=1, albedo=0.5, samples=8),
                             samples, progress=False, threads=1)
    assert again.texels.tobytes() == grey.texels.tobytes()
