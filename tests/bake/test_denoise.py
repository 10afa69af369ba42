"""bake/denoise.py: OIDN lightmap denoising in chart-isolated canvases (synthetic atlases)."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import ndimage

from jaxlm.baker import denoise as dn
from jaxlm.baker.lighting import combine
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.channels import CHANNELS


def atlas(*boxes, size=(128, 128)):
    """Samples of an atlas covering boxes (y0, y1, x0, x1): texel_xy (N, 2), box id (N,)."""
    mask = np.zeros(size[::-1], np.int32)
    for k, (y0, y1, x0, x1) in enumerate(boxes):
        mask[y0:y1, x0:x1] = k + 1
    yx = np.argwhere(mask > 0)
    return yx[:, ::-1].astype(np.int32), mask[yx[:, 0], yx[:, 1]] - 1


def mc_noise(mean, rel, seed, channels=3):
    """Monte-Carlo-like noise: gamma-distributed values with the given mean and relative std."""
    rng = np.random.default_rng(seed)
    k = 1.0 / rel**2
    mean = np.asarray(mean, np.float64)[:, None]
    return (mean * rng.gamma(k, 1.0 / k, size=(len(mean), channels))).astype(np.float32)


def test_chart_labels_separates_padded_charts():
    xy, box = atlas((10, 40, 10, 40), (10, 40, 41, 70), (50, 60, 10, 20))
    labels = dn.chart_labels(xy, (128, 128))
    assert len(np.unique(labels)) == 3
    for k in range(3):
        assert len(np.unique(labels[box == k])) == 1


def test_fill_dilates_from_the_nearest_texel():
    # two constant charts one texel apart: every empty texel takes the value of the nearest one
    xy, box = atlas((10, 60, 10, 30), (10, 60, 31, 50))
    values = np.where(box[:, None] == 0, 5.0, 2.0).astype(np.float32).repeat(3, 1)
    layout = dn.plan_fill(xy, (128, 128), box)
    filled = dn.fill_atlas(values, layout)
    assert filled.shape == (128, 128, 3) and np.all(filled > 0)
    np.testing.assert_allclose(filled[:, :20], 5.0, rtol=1e-6)        # left of chart 0
    np.testing.assert_allclose(filled[:, 60:], 2.0, rtol=1e-6)        # right of chart 1
    np.testing.assert_allclose(filled[70:, 12], 5.0, rtol=1e-6)       # below chart 0


def test_black_chart_next_to_lit_chart_stays_black():
    xy, box = atlas((10, 60, 10, 60), (10, 60, 61, 110))     # one empty texel column between
    noisy = mc_noise(np.where(box == 0, 100.0, 0.0), 0.05, seed=1)
    out = dn.denoise_atlas(noisy, xy, (128, 128))
    assert np.all(out[box == 1] == 0.0)
    assert np.all(out[box == 0] > 0)
    border = (box == 0) & (xy[:, 0] == 59)                  # the lit texels beside the black chart
    assert abs(out[border].mean(dtype=np.float64) / 100.0 - 1) < 0.01


def test_dim_chart_next_to_bright_chart_is_not_biased():
    xy, box = atlas((10, 60, 10, 60), (61, 111, 10, 60))    # one empty texel row between
    mean = np.where(box == 0, 100.0, 1.0)
    out = dn.denoise_atlas(mc_noise(mean, 0.03, seed=2), xy, (128, 128))
    dim = out[box == 1].astype(np.float64)
    assert abs(dim.mean() - 1.0) < 0.005


def test_noise_free_flat_chart_stays_flat_to_the_border():
    # an irregular (disc) chart: the margin fill keeps OIDN from darkening its border
    yy, xx = np.mgrid[:96, :96]
    yx = np.argwhere((yy - 48) ** 2 + (xx - 48) ** 2 < 30**2)
    xy = yx[:, ::-1].astype(np.int32)
    out = dn.denoise_atlas(np.full((len(xy), 3), 2.5, np.float32), xy, (96, 96))
    assert np.max(np.abs(out / 2.5 - 1)) <= 0.003


def test_noisy_flat_chart_comes_out_flat_and_unbiased():
    xy, _ = atlas((4, 124, 4, 124))
    out = dn.denoise_atlas(mc_noise(np.ones(len(xy)), 0.02, seed=3), xy, (128, 128))
    dev = np.abs(out.astype(np.float64) - 1.0)
    assert np.median(dev) <= 0.003
    assert abs(out.mean(dtype=np.float64) - 1.0) <= 0.003


def test_noise_between_two_seeds_drops_at_least_5x():
    xy, _ = atlas((4, 124, 4, 124))
    shade = 0.5 + xy[:, 0] / 128.0                           # a smooth gradient
    a, b = (mc_noise(shade, 0.05, seed=s) for s in (4, 5))
    da, db = (dn.denoise_atlas(v, xy, (128, 128)) for v in (a, b))
    raw = np.std((a - b) / shade[:, None])
    denoised = np.std((da - db) / shade[:, None])
    assert raw / denoised >= 5.0


def test_same_bytes_and_oidn_runs_once_per_distinct_map(monkeypatch):
    xy, box = atlas((10, 40, 10, 40), (50, 80, 50, 80))
    values = np.concatenate([mc_noise(np.ones(len(xy)), 0.05, seed=6),
                             np.zeros((len(xy), 3), np.float32)], axis=1)
    calls = []
    real = dn.pyoidn.denoise
    monkeypatch.setattr(dn.pyoidn, "denoise", lambda *a, **k: calls.append(1) or real(*a, **k))
    first = dn.denoise_atlas(values, xy, (128, 128))
    assert len(calls) == 1                                    # the zero map did not run
    assert np.all(first[:, 3:] == 0)
    twins = dn.denoise_atlas(np.concatenate([values[:, :3]] * 2, axis=1), xy, (128, 128))
    assert len(calls) == 2                                    # equal maps: one OIDN run
    assert np.array_equal(twins[:, :3], first[:, :3]) and np.array_equal(twins[:, 3:], first[:, :3])
    assert first.tobytes() == dn.denoise_atlas(values, xy, (128, 128)).tobytes()


@pytest.mark.parametrize("bad, message", [
    (lambda v: v[:, :2], "values must be"),
    (lambda v: np.where(v > 1.5, np.nan, v), "NaN"),
    (lambda v: -v, "non-negative"),
])
def test_bad_input_raises(bad, message):
    xy, _ = atlas((10, 40, 10, 40))
    with pytest.raises(JaxlmError, match=message):
        dn.denoise_atlas(bad(mc_noise(np.ones(len(xy)), 0.2, seed=7)), xy, (128, 128))


def lighting_of(exact, stochastic, stderr=0.05):
    """A stand-in Lighting whose stochastic channels have standard error `stderr`."""
    exact, stochastic = exact.astype(np.float32), stochastic.astype(np.float32)
    return SimpleNamespace(texels=combine(exact, stochastic), delta=exact, stochastic=stochastic,
                           timings={}, variance=np.full(stochastic.shape, stderr ** 2, np.float32))


def flat_samples(xy):
    """Stand-in Samples of a flat atlas: normals +z, one RNM basis."""
    basis = np.broadcast_to(np.eye(3), (len(xy), 3, 3))
    return SimpleNamespace(texel_xy=xy, atlas_size=(128, 128), extra={},
                           normal=np.tile([0.0, 0.0, 1.0], (len(xy), 1)), basis=basis)


def test_denoise_lighting_keeps_exact_part_and_directions():
    xy, _ = atlas((8, 72, 8, 72))
    samples = flat_samples(xy)
    n = len(xy)
    exact = np.zeros((n, 30), np.float32)
    sharp = np.where(xy[:, 0] < 40, 3.0, 0.0)                 # a hard delta-light shadow edge
    colour = [c for c, name in enumerate(CHANNELS) if ".dir." not in name]
    exact[:, colour] = sharp[:, None]
    exact[:, 0:3] = (0.0, 0.0, 1.0)                           # hq.dir of the delta light
    stochastic = np.zeros((n, 30), np.float32)
    stochastic[:, colour] = mc_noise(np.ones(n), 0.05, seed=8, channels=len(colour))
    stochastic[:, 15:18] = (1.0, 0.0, 0.0)                    # lq.dir of a sampled light
    lighting = lighting_of(exact, stochastic)
    texels = dn.denoise_lighting(lighting, samples, progress=False)
    dirs = [0, 1, 2, 15, 16, 17]                              # a constant sampled dir stays
    assert np.array_equal(texels[:, dirs], lighting.texels[:, dirs])
    b_maps = [c for c, name in enumerate(CHANNELS) if name.split(".")[1] in ("b0", "b1", "b2")]
    residual = texels[:, b_maps] - exact[:, b_maps]           # the denoised stochastic part
    assert np.all(np.abs(np.median(residual, axis=0) - 1.0) < 0.01)
    assert np.std(residual) < np.std(stochastic[:, b_maps]) / 5
    assert "denoise" in lighting.timings


def test_texels_no_sampled_light_reached_stay_black_inside_a_lit_chart():
    xy, _ = atlas((8, 72, 8, 72))
    samples = flat_samples(xy)
    n = len(xy)
    colour = [c for c, name in enumerate(CHANNELS) if ".dir." not in name]
    stochastic = np.zeros((n, 30), np.float32)
    stochastic[:, colour] = mc_noise(np.ones(n), 0.05, seed=9, channels=len(colour))
    hidden = (np.abs(xy[:, 0] - 40) < 4) & (np.abs(xy[:, 1] - 40) < 4)   # under a box
    stochastic[hidden] = 0
    for smooth in (False, True):
        texels = dn.denoise_lighting(lighting_of(np.zeros((n, 30)), stochastic), samples,
                                     smooth=smooth, progress=False)
        assert np.all(texels[hidden] == 0) and np.all(texels[~hidden][:, colour] > 0)


def test_denoise_lighting_does_not_run_when_off_or_nothing_sampled(monkeypatch):
    monkeypatch.setattr(dn.pyoidn, "denoise", lambda *a, **k: pytest.fail("OIDN ran"))
    xy, _ = atlas((8, 40, 8, 40))
    samples = SimpleNamespace(texel_xy=xy, atlas_size=(128, 128), extra={})
    noisy = lighting_of(np.zeros((len(xy), 30)), np.ones((len(xy), 30)))
    assert dn.denoise_lighting(noisy, samples, enabled=False) is noisy.texels
    delta = np.ones((len(xy), 30), np.float32)
    delta_only = SimpleNamespace(texels=delta, delta=delta, stochastic=None, timings={})
    assert dn.denoise_lighting(delta_only, samples) is delta_only.texels


# --- end to end: the baker's own GI bakes -------------------------------------------------

def bake(d, **settings):
    """bake_scene of a scene dict with denoising off, so one lighting pass serves both ways."""
    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.scene import scene_from_dict

    d = {**d, "bake": {**d["bake"], **settings, "denoise": False}}
    return bake_scene(scene_from_dict(d, "."), progress=False, log=None)


def b_maps(texels):
    return texels[:, [c for c, name in enumerate(CHANNELS)
                      if name.split(".")[1] in ("b0", "b1", "b2")]]


def median_seed_noise(a, b):
    """Median over lit b-map entries of |a - b| / (sqrt(2) * mean): relative noise per texel."""
    a, b = b_maps(a).astype(np.float64), b_maps(b).astype(np.float64)
    mean = 0.5 * (a + b)
    lit = mean > 1e-3 * mean.mean()
    return float(np.median(np.abs(a - b)[lit] / mean[lit]) / np.sqrt(2))


@pytest.fixture(scope="module")
def cornell_gi():
    """The Cornell box, 1 bounce, its lamp plus a sky through the open side, 16 spp, two seeds:
    (results, denoised texels) per seed."""
    from jaxlm.baker.builtin import cornell_dict

    d = cornell_dict()
    d["lights"].append({"type": "sky", "radiance": [0.4, 0.5, 0.6]})
    out = []
    for seed in (0, 1):
        result = bake(d, resolution=256, bounces=1, samples=16, seed=seed)
        out.append((result, dn.denoise_lighting(result.lighting, result.samples, progress=False)))
    return out


@pytest.mark.slow
def test_denoising_cuts_the_noise_between_two_seeds_5x(cornell_gi):
    (ra, da), (rb, db) = cornell_gi
    raw = median_seed_noise(ra.texels, rb.texels)
    denoised = median_seed_noise(da, db)
    assert raw > 0.05                                     # a genuinely noisy bake
    assert raw / denoised >= 5.0, (raw, denoised)


@pytest.mark.slow
@pytest.mark.mitsuba
def test_denoised_bake_is_unbiased_against_mitsuba(cornell_gi):
    from jaxlm.reference import mitsuba as mitsuba_ref

    if reason := mitsuba_ref.unavailable():
        pytest.skip(reason)
    result, denoised = cornell_gi[0]
    baked = result.baked()
    idx = np.sort(np.random.default_rng(0).choice(len(denoised), 400, replace=False))
    for config in ("hq", "lq"):
        ref = mitsuba_ref.reference_irradiance(baked, config, idx, spp=1024, seed=0)
        ours = mitsuba_ref.baked_basis(denoised[idx], config)
        ratio = ours.sum() / ref.sum()
        assert abs(ratio - 1) <= 0.02, (config, ratio)


# An open floor under a sky, a closed box standing on it and, sealed inside the box, a small
# cube: no light ever reaches the small cube, which xatlas packs among lit charts.
BOXED = {"meshes": [
    {"shape": "rectangle", "transform": [[5, 0, 0, 0], [0, 5, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
    {"shape": "cube", "transform": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 2], [0, 0, 0, 1]]},
    {"shape": "cube", "transform": [[0.3, 0, 0, 0], [0, 0.3, 0, 0], [0, 0, 0.3, 2], [0, 0, 0, 1]]}],
    "lights": [{"type": "sky", "radiance": [1.0, 1.0, 1.0]}],
    "bake": {"resolution": 128, "bounces": 1, "samples": 16, "seed": 0}}


def test_sealed_black_charts_stay_black_beside_lit_ones():
    result = bake(BOXED)
    face, xy = result.samples.face, result.samples.texel_xy
    sealed = face >= 2 + 12                                 # the inner cube's faces
    lit = ~sealed & (b_maps(result.texels).max(axis=1) > 0)
    assert sealed.any() and np.all(result.texels[sealed] == 0)
    # the sealed charts lie within OIDN's reach of lit ones (it leaks ~0.4% at 4 texels)
    w, h = result.samples.atlas_size
    dark = np.ones((h, w), bool)
    dark[xy[lit, 1], xy[lit, 0]] = False
    assert ndimage.distance_transform_edt(dark)[xy[sealed, 1], xy[sealed, 0]].min() <= 8
    denoised = dn.denoise_lighting(result.lighting, result.samples, progress=False)
    assert np.all(denoised[sealed] == 0)


def test_evenly_lit_floor_comes_out_flat():
    # the floor alone under a uniform sky (sampled, and self-normalised by the baker, so the
    # input is flat): the dilation keeps OIDN from darkening its border; noisy flat input is
    # test_noisy_flat_chart_comes_out_flat_and_unbiased's case
    floor = {**BOXED, "meshes": BOXED["meshes"][:1]}
    result = bake(floor, samples=16)
    denoised = b_maps(dn.denoise_lighting(result.lighting, result.samples, progress=False))
    assert "denoise" in result.lighting.timings              # the denoiser did run
    deviation = np.abs(denoised / denoised.mean(axis=0, dtype=np.float64) - 1)
    assert deviation.max() <= 0.003, deviation.max()
