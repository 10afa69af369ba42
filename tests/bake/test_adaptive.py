"""bake/adaptive.py: round-based adaptive sampling against a synthetic estimator."""

import numpy as np
import pytest

from jaxlm.baker.adaptive import sample_adaptively
from jaxlm.contracts.errors import JaxlmError


def synthetic(mu, sigma, max_rounds=200, seed=0):
    """An estimator whose round means are mu + sigma/sqrt(spp) * z[texel, round], keyed by texel
    and round (not by batch), as the bake's estimator must be. mu, sigma: (N, C)."""
    z = np.random.default_rng(seed).standard_normal((len(mu), max_rounds, mu.shape[1]))
    calls = []

    def estimate_round(idx, spp, round_):
        calls.append((len(idx), spp))
        return mu[idx] + sigma[idx] / np.sqrt(spp) * z[idx, round_]

    return estimate_round, calls


def test_quiet_texels_stop_early_noisy_ones_hit_the_cap():
    n = 400
    mu = np.ones((n, 3))
    sigma = np.where(np.arange(n)[:, None] < n // 2, 0.01, 1.0) * np.ones((1, 3))
    est, _ = synthetic(mu, sigma)
    out = sample_adaptively(est, n, samples=256, noise_target=0.01, progress=False)
    assert np.all(out.spp[: n // 2] == 64)                   # min_rounds x 16
    assert np.all(out.spp[n // 2:] == 256)
    assert out.total == 64 * (n // 2) + 256 * (n // 2)
    assert "per texel" in out.describe(256)


def test_stopped_texels_reach_about_the_target():
    n = 2000
    mu = np.full((n, 3), 2.0)
    sigma = np.full((n, 3), 0.6)                             # 0.01 needs ~300 samples
    est, _ = synthetic(mu, sigma, seed=1)
    out = sample_adaptively(est, n, samples=4096, noise_target=0.01, progress=False)
    assert 150 < out.spp.mean() < 700
    rel_err = np.abs(out.mean.sum(axis=1) / 6.0 - 1)
    assert np.sqrt(np.mean(rel_err**2)) < 0.015              # target 0.01, up to variance noise
    assert np.all(out.spp < 4096)


def test_cap_not_a_multiple_of_the_round_and_black_texels():
    mu = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    sigma = np.array([[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]])
    est, calls = synthetic(mu, sigma)
    out = sample_adaptively(est, 2, samples=72, noise_target=1e-3, progress=False)
    assert out.spp.tolist() == [64, 72]                      # black: min_rounds; noisy: the cap
    assert calls[-1] == (1, 8)
    assert np.all(out.mean[0] == 0)


def test_same_seed_same_bytes():
    mu = np.random.default_rng(3).uniform(0.5, 2.0, (300, 6))
    sigma = mu * 0.3
    runs = [sample_adaptively(synthetic(mu, sigma, seed=4)[0], 300, samples=512,
                              noise_target=0.02, progress=False) for _ in range(2)]
    assert runs[0].mean.tobytes() == runs[1].mean.tobytes()
    assert np.array_equal(runs[0].spp, runs[1].spp)


@pytest.mark.parametrize("target", [0.0, -0.1, float("nan")])
def test_bad_noise_target_raises(target):
    est, _ = synthetic(np.ones((2, 3)), np.ones((2, 3)))
    with pytest.raises(JaxlmError, match="noise_target"):
        sample_adaptively(est, 2, samples=64, noise_target=target, progress=False)


@pytest.fixture(scope="module")
def cornell_small():
    from jaxlm.baker.raster import rasterize
    from jaxlm.baker.builtin import cornell_dict
    from jaxlm.baker.scene import scene_from_dict
    from jaxlm.baker.trace import Tracer
    from jaxlm.baker.unwrap import unwrap

    d = cornell_dict()
    d["lights"].append({"type": "sky", "radiance": [0.4, 0.5, 0.6]})
    d["bake"].update(resolution=64, samples=128, bounces=1)
    scene = scene_from_dict(d, ".")
    tracer = Tracer(scene.vertices, scene.faces)
    unwrapped = unwrap(scene.vertices, scene.faces, resolution=64)
    return scene, tracer, rasterize(scene, unwrapped, tracer, progress=False)


def test_adaptive_bake_spends_less_where_quiet_and_agrees_with_fixed(cornell_small):
    from jaxlm.baker.adaptive import compute_lighting_adaptive
    from jaxlm.baker.lighting import compute_lighting

    scene, tracer, samples = cornell_small
    lines = []
    lighting, spent = compute_lighting_adaptive(scene, samples, noise_target=0.05, tracer=tracer,
                                                progress=False, log=lines.append)
    assert spent.spp.min() >= 64 and spent.spp.max() <= 128
    assert 64 * len(spent.spp) < spent.total < 128 * len(spent.spp)   # some stopped early
    assert "per texel" in lines[0]
    again, _ = compute_lighting_adaptive(scene, samples, noise_target=0.05, tracer=tracer,
                                         progress=False, log=None)
    assert again.texels.tobytes() == lighting.texels.tobytes()
    fixed = compute_lighting(scene, samples, progress=False, tracer=tracer)
    assert np.array_equal(lighting.delta, fixed.delta)                 # the exact part
    b = [c for c in range(30) if c % 15 >= 6]
    ratio = lighting.texels[:, b].sum(dtype=np.float64) / fixed.texels[:, b].sum(dtype=np.float64)
    assert abs(ratio - 1) < 0.02
    dirs = np.linalg.norm(lighting.texels[:, 15:18], axis=1)
    assert np.allclose(dirs[dirs > 0], 1, atol=1e-5)


def test_bake_noise_target_setting_runs_adaptive_and_prints_the_spend():
    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.builtin import cornell_dict
    from jaxlm.baker.scene import scene_from_dict

    d = cornell_dict()
    d["bake"].update(resolution=32, samples=64, noise_target=0.5)
    lines = []
    result = bake_scene(scene_from_dict(d, "."), progress=False, log=lines.append)
    spend = [line for line in lines if line.startswith("adaptive sampling:")]
    assert len(spend) == 1 and "per texel" in spend[0]
    assert np.all(np.isfinite(result.texels))
    d["bake"]["noise_target"] = -1
    with pytest.raises(JaxlmError, match="noise_target"):
        scene_from_dict(d, ".")
