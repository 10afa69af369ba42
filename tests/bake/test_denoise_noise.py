"""Noise-guided denoising (issue 15): the lighting stage's per-texel noise estimate, the
denoiser's clamps and kept maps, the noise report, and the same bytes on any thread count."""

import dataclasses

import numba
import numpy as np
import pytest

from jaxlm.baker import denoise as dn
from jaxlm.contracts.channels import CHANNELS

from test_denoise import atlas, flat_samples, lighting_of, mc_noise

COLOUR = [c for c, name in enumerate(CHANNELS) if ".dir." not in name]


def curved_bake(threads=None, resolution=40, **settings):
    """bake_scene of jaxlm.reference.cases' curved-object scene (at resolution 40)."""
    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.scene import scene_from_dict
    from jaxlm.reference.cases import curved

    d, base = curved(resolution=resolution, samples=64, **settings)
    return bake_scene(scene_from_dict(d, base), progress=False, log=None, threads=threads)


def test_estimated_noise_matches_the_spread_between_two_seeds():
    a, b = (curved_bake(seed=seed, denoise=False).lighting for seed in (0, 1))
    diff = (a.stochastic[:, COLOUR].astype(np.float64) - b.stochastic[:, COLOUR]) ** 2
    predicted = a.variance[:, COLOUR].astype(np.float64) + b.variance[:, COLOUR]
    lit = (a.stochastic[:, COLOUR] > 0) & (b.stochastic[:, COLOUR] > 0)
    ratio = np.sqrt(diff[lit].mean() / predicted[lit].mean())
    assert 0.7 <= ratio <= 1.4, ratio          # the RMS spread the estimate predicts, +-40%


def test_denoised_values_stay_within_their_noise_and_quiet_maps_are_kept():
    xy, _ = atlas((8, 72, 8, 72))
    n = len(xy)
    stochastic = np.zeros((n, 30), np.float32)
    stochastic[:, COLOUR] = mc_noise(np.ones(n), 0.05, seed=11, channels=len(COLOUR))
    noisy = lighting_of(np.zeros((n, 30)), stochastic, stderr=0.05)
    texels = dn.denoise_lighting(noisy, flat_samples(xy), progress=False)
    reach = dn.CLAMP_SE * 0.05 * (1 + 1e-6)
    assert np.all(np.abs(texels[:, COLOUR] - stochastic[:, COLOUR]) <= reach)
    assert np.std(texels[:, COLOUR]) < np.std(stochastic[:, COLOUR]) / 2     # still denoised
    quiet = lighting_of(np.zeros((n, 30)), stochastic, stderr=0.002)        # 0.2% < 1%: kept
    assert np.array_equal(dn.denoise_lighting(quiet, flat_samples(xy), progress=False), quiet.texels)
    assert np.all(quiet.noise.kept == 1.0) and np.all(noisy.noise.kept == 0.0)


def test_the_clamp_keeps_colour_within_k_standard_errors_and_dir_as_it_is():
    rng = np.random.default_rng(3)
    noisy = rng.random((500, 30), dtype=np.float32)
    denoised = (noisy + rng.normal(0, 0.3, noisy.shape)).astype(np.float32)
    variance = (rng.random((500, 30)) * 0.01).astype(np.float32)
    variance[::7] = np.inf                                   # unknown noise: only >= 0 holds
    out = dn.clamp_to_noise(denoised, noisy, variance)
    x, reach = noisy[:, COLOUR].astype(np.float64), 2.0 * np.sqrt(variance[:, COLOUR].astype(np.float64))
    expected = np.clip(denoised[:, COLOUR], np.maximum(x - reach, 0.0), x + reach).astype(np.float32)
    assert np.array_equal(out[:, COLOUR], expected)
    direction = [c for c in range(30) if c not in COLOUR]
    assert np.array_equal(out[:, direction], denoised[:, direction])
    assert out.dtype == np.float32 and not np.shares_memory(out, denoised)


def test_the_bake_reports_its_noise_and_gives_the_same_bytes_on_any_thread_count():
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = curved_bake(threads=1)
    finally:
        numba.set_num_threads(threads)
    two = curved_bake(threads=2)
    assert one.texels.tobytes() == two.texels.tobytes()
    report = two.noise
    assert report is not None and len(report.maps) == 8 and len(report.lines()) == 8
    before, after = report.before[:, 0], report.after[:, 0]        # medians per map
    assert np.all(np.isfinite(before)) and np.all(after <= before) and np.all(before > 0)


def test_baked_npz_stores_the_noise_and_loads_without_it(tmp_path):
    from jaxlm.contracts.baked import NOISE_STATS, Baked
    from jaxlm.contracts.errors import JaxlmError

    result = curved_bake()
    baked = result.baked()
    np.testing.assert_array_equal(baked.noise, result.noise.table())
    assert baked.noise.shape == (8, len(NOISE_STATS)) and baked.noise.dtype == np.float32
    baked.save(tmp_path / "baked.npz")
    np.testing.assert_array_equal(Baked.load(tmp_path / "baked.npz").noise, baked.noise)
    arrays = baked.arrays()
    del arrays["noise"]                                  # a file from before the noise was stored
    assert Baked.from_arrays(arrays).noise is None
    for bad in (baked.noise[:, :4], -baked.noise, np.full_like(baked.noise, np.inf)):
        with pytest.raises(JaxlmError, match="'noise'"):
            Baked.from_arrays({**arrays, "noise": bad})


def turned_bases(n, seed):
    """(n, 3, 3) orthonormal RNM bases about +z, each turned by a random angle about it."""
    b0 = np.array([[np.sqrt(2 / 3), 0, 1 / np.sqrt(3)], [-1 / np.sqrt(6), 1 / np.sqrt(2), 1 / np.sqrt(3)],
                   [-1 / np.sqrt(6), -1 / np.sqrt(2), 1 / np.sqrt(3)]])
    a = np.random.default_rng(seed).uniform(0, 2 * np.pi, n)
    turn = np.zeros((n, 3, 3))
    turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1] = np.cos(a), -np.sin(a), np.sin(a), np.cos(a)
    turn[:, 2, 2] = 1
    return np.einsum("nij,kj->nki", turn, b0)


def test_b_maps_average_in_a_form_that_does_not_turn_with_the_basis():
    basis = turned_bases(50, seed=1)
    u, n = dn.basis_tangents(basis)
    light = np.array([0.3, 0.5, 0.2])                          # an L1 field: b_k = 1 + b_k·light
    b = (1.0 + basis @ light)[..., None].repeat(3, axis=2)   # (n, 3 lobes, 3 RGB)
    s, g = dn.basis_free(b, u)
    np.testing.assert_allclose(dn.basis_bound(s, g, u, n), b, atol=1e-12)   # exact both ways
    np.testing.assert_allclose(s, s[:1].repeat(50, 0), atol=1e-12)          # the same for every turn
    np.testing.assert_allclose(g, g[:1].repeat(50, 0), atol=1e-12)
    moved = dn.basis_bound(s[::-1], g[::-1], u, n)                           # another texel's values
    np.testing.assert_allclose(moved, b, atol=1e-12)


def test_pooled_variance_lifts_the_rough_per_texel_underestimates_within_each_chart():
    xy, box = atlas((8, 40, 8, 40), (8, 40, 40, 72))            # two charts that touch
    n = len(xy)
    true = np.where(box == 0, 1.0, 4.0)[:, None] * np.ones((1, 3))
    rough = true * np.random.default_rng(3).chisquare(3, (n, 1)) / 3    # 4 rounds: 3 dof
    rough[box == 1] = 4.0                                      # the bright chart's, exact
    normal = np.tile([0.0, 0.0, 1.0], (n, 1))
    pooled = dn.pool_variance(rough, np.ones(n, bool), normal, box, xy, (128, 128))
    assert np.all(pooled >= rough.astype(np.float32))          # a firefly keeps its own
    inner = (box == 0) & (xy[:, 1] > 10) & (xy[:, 1] < 38) & (xy[:, 0] > 10) & (xy[:, 0] < 36)
    assert np.mean(rough[inner, 0] < 0.5) > 0.25               # chi-square, 3 dof: 32%
    assert np.mean(pooled[inner, 0] < 0.5) < 0.01
    # the border column beside the 4x brighter chart pools nothing of it (mixed: ~1.7x)
    assert pooled[xy[:, 0] == 39].mean() < 1.2 * pooled[inner].mean()


def test_oidn_runs_only_where_the_noise_is_unknown_or_the_smoothing_off(monkeypatch):
    xy, _ = atlas((8, 72, 8, 72), (80, 83, 80, 83))                     # 64² and 9 texels
    n = len(xy)
    stochastic = np.zeros((n, 30), np.float32)
    stochastic[:, COLOUR] = mc_noise(np.ones(n), 0.05, seed=4, channels=len(COLOUR))
    seen = []
    atlas_denoise = dn.denoise_atlas
    monkeypatch.setattr(dn, "denoise_atlas", lambda v, *a, **k: seen.append(len(v)) or atlas_denoise(v, *a, **k))
    guided = lighting_of(np.zeros((n, 30)), stochastic, stderr=0.05)
    texels = dn.denoise_lighting(guided, flat_samples(xy), progress=False)
    assert seen == [] and np.std(texels[:, COLOUR]) < np.std(stochastic[:, COLOUR]) / 3
    dn.denoise_lighting(guided, flat_samples(xy), smooth=False, progress=False)
    for variance in (None, np.full((n, 30), np.inf, np.float32)):   # not measured; one round
        unknown = lighting_of(np.zeros((n, 30)), stochastic)
        unknown.variance = variance
        dn.denoise_lighting(unknown, flat_samples(xy), progress=False)
    assert seen == [n, n, n]


def test_atlas_row_bands_cover_every_row_once_with_about_the_asked_texels():
    y = np.repeat(np.arange(10), [5, 0, 7, 1, 1, 9, 0, 0, 3, 4])
    bands = dn.row_bands(y, 12, 8)
    assert bands[0][0] == 0 and bands[-1][1] == 12
    assert all(a[1] == b[0] and a[0] < a[1] for a, b in zip(bands, bands[1:]))
    counts = [np.count_nonzero((y >= y0) & (y < y1)) for y0, y1 in bands]
    assert sum(counts) == len(y) and len(bands) >= 3 and max(counts) <= 8 + 9
    assert dn.row_bands(y, 12, 1000) == [(0, 12)]


@pytest.fixture(scope="module")
def curved_96():
    """The curved-object scene at resolution 96 (96 atlas rows: 3 halos), not denoised."""
    return curved_bake(resolution=96, denoise=False)


@pytest.mark.parametrize("smooth, variance", [(True, "measured"), (True, "one round"), (False, "measured")])
def test_denoising_in_bands_of_rows_gives_the_same_bytes_as_the_whole_atlas(curved_96, smooth, variance,
                                                                            monkeypatch):
    lighting, samples = curved_96.lighting, curved_96.samples
    lighting = dataclasses.replace(lighting, variance=np.full_like(lighting.variance, np.inf)
                                   if variance == "one round" else lighting.variance)
    whole = dn.denoise_lighting(lighting, samples, smooth=smooth, progress=False, band_texels=1 << 30)
    report = lighting.noise.table()
    band = len(samples.texel_xy) // 12
    assert len(dn.row_bands(samples.texel_xy[:, 1], int(samples.atlas_size[1]), band)) >= 8
    banded = dn.denoise_lighting(lighting, samples, smooth=smooth, progress=False, band_texels=band)
    assert banded.tobytes() == whole.tobytes()
    assert not np.array_equal(whole, lighting.texels)                          # it did denoise
    np.testing.assert_array_equal(lighting.noise.table(), report)
    if smooth:                                    # the halo is needed: half of it is not enough
        monkeypatch.setattr(dn, "HALO_ROWS", dn.HALO_ROWS // 2)
        short = dn.denoise_lighting(lighting, samples, smooth=smooth, progress=False, band_texels=band)
        assert short.tobytes() != whole.tobytes()
