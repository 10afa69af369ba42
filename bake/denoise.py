"""Denoise the stochastic part of a bake with Intel Open Image Denoise's lightmap filter.

OIDN ("RTLightmap", HDR) is a convolutional network with a receptive field far wider than the
texel xatlas leaves between charts, and it sees the atlas as one image. Three things keep charts
apart and keep empty texels out:

1. per-chart exposure: every chart is divided by its own mean before OIDN and multiplied back
   after. The network then sees every chart at a level near 1, so what crosses a chart border
   is texture, not brightness (a dim chart beside a bright one is not lit up by it), and every
   chart gets the same denoising strength (OIDN's HDR auto-exposure is global: a chart 100x
   darker than the map's bright parts would be denoised ~3x less);
2. dilation: empty texels are filled with the Gaussian-weighted mean of the (normalised)
   covered texels within `FILL_RADIUS` (between two charts it mixes both, which at their
   normalised levels is harmless), and farther out with that value at the nearest covered
   texel. Left black, empty texels darken chart borders by up to ~50%; a plain nearest-texel
   fill smears the noise of border texels outward into streaks, which the network keeps as
   detail. Only covered texels are read back;
3. range clamp: each result is clamped to the range its chart's noisy texels spanned, per
   channel: OIDN never adds light that a chart's own samples did not see. A black chart stays
   exactly black (its scale is 0), and is shown to the network at the neutral level 1, so
   that it does not darken the border of a lit neighbour either.

Per-chart tiles with private margins would isolate charts fully, but real levels have tens of
thousands of charts of a few texels (the monastery at 1024²: 35k charts, mean 6 texels), for
which such a canvas is 60x the texel count; the atlas itself is ~1-5x.

After OIDN, an edge-aware a-trous filter within each chart (`smooth_charts`) averages what
OIDN leaves (~1.5% at 64 samples on the monastery, against the merge rule's 1%) where the
lighting is smooth, and stops at chart borders, creases (normals) and light edges (relative
luminance steps, per map). It also smooths the sampled light's dir (OIDN takes no signed
values; a sky dir at 64 samples scatters by ~1.5 degrees), as dom-weighted vectors.

Only sampled effects are denoised (sky, rect lights, indirect: `Lighting.stochastic`); delta
lights are exact (`Lighting.delta`) and are recombined untouched by the lighting stage's own
`combine` (b maps add; dom/dir from the stronger part). A chart of one texel, or a few, is
left nearly as noisy as it came: there is nothing around it in the atlas to average with.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numba
import numpy as np
import pyoidn
from scipy import ndimage
from tqdm import tqdm

from jaxlm.baker.lighting import combine
from jaxlm.contracts.arrays import nearest_covered, unit_or_zero
from jaxlm.contracts.channels import CHANNELS, CONFIGS, config_columns, map_columns
from jaxlm.contracts.errors import JaxlmError

# dom, b0, b1, b2 of each config; the dir channels stay as baked (unit vectors, not HDR colour)
COLOUR_CHANNELS = np.array([c for c, name in enumerate(CHANNELS) if ".dir." not in name])
FILL_SIGMA = 2.0    # Gaussian of the dilation, in texels
FILL_RADIUS = 6     # its truncation
# The edge-aware smoothing after OIDN (`smooth_charts`), chosen on a 21k-texel monastery crop
# against its 4096-sample bake: at 64 samples it triples the merge reduction (11% -> 31%) and
# lowers the median error against that bake (1.22% -> 1.07%); wider or more lenient settings
# merge more but err more (sigma 0.3: 40%, 1.5%)
SMOOTH_LEVELS = 4        # a-trous levels: steps 1, 2, 4, 8 texels, a reach of 2 (2^L - 1) = 30
SMOOTH_SIGMA = 0.1       # range stop: relative luminance difference of a map, per level ...
SMOOTH_DECAY = 0.5       # ... times this at each level
SMOOTH_NORMAL_POWER = 64.0   # normal stop: weight (n_i . n_j)^power
_B3 = np.array([1 / 16, 1 / 4, 3 / 8, 1 / 4, 1 / 16])   # the a-trous B3-spline taps


@dataclass(frozen=True)
class AtlasFill:
    """How a map is laid out in the atlas and how its empty texels are filled.

    shape: (H, W). texel_flat: int64 (N,) flat atlas index of each sample.
    covered: bool (H, W). near: bool (H, W) empty texels within FILL_RADIUS of a covered one.
    source: int64 (H, W) flat index of the nearest covered texel.
    weight: float32 (H, W) Gaussian weight of the covered texels around each texel.
    chart: int64 (N,) chart of each sample, 0..K-1.
    chart_order: int64 (N,) samples sorted by chart; chart_start: int64 (K,) first of each chart.
    """

    shape: tuple[int, int]
    texel_flat: np.ndarray
    covered: np.ndarray
    near: np.ndarray
    source: np.ndarray
    weight: np.ndarray
    chart: np.ndarray
    chart_order: np.ndarray
    chart_start: np.ndarray


def chart_labels(texel_xy: np.ndarray, atlas_size) -> np.ndarray:
    """Charts as 8-connected components of covered atlas texels.

    texel_xy: int (N, 2) pixel (x, y) of each sample; atlas_size: (W, H).
    Returns int32 (N,) chart index per sample, 0..K-1. Correct while xatlas pads charts >= 1 texel
    apart; a chart that rasterizes into several pieces becomes several charts (harmless).
    """
    width, height = int(atlas_size[0]), int(atlas_size[1])
    mask = np.zeros((height, width), bool)
    mask[texel_xy[:, 1], texel_xy[:, 0]] = True
    labels, _ = ndimage.label(mask, structure=np.ones((3, 3), bool))
    return (labels[texel_xy[:, 1], texel_xy[:, 0]] - 1).astype(np.int32)


def plan_fill(texel_xy: np.ndarray, atlas_size, chart_id: np.ndarray) -> AtlasFill:
    """The layout and dilation shared by every map of one atlas.

    texel_xy: int (N, 2) atlas pixel (x, y); atlas_size: (W, H); chart_id: int (N,) any labels.
    """
    width, height = int(atlas_size[0]), int(atlas_size[1])
    _, chart = np.unique(chart_id, return_inverse=True)
    chart = chart.reshape(-1).astype(np.int64)
    order = np.argsort(chart, kind="stable")
    start = np.flatnonzero(np.r_[True, chart[order][1:] != chart[order][:-1]])
    texel_flat = texel_xy[:, 1].astype(np.int64) * width + texel_xy[:, 0]
    covered = np.zeros((height, width), bool)
    covered.flat[texel_flat] = True
    dist, idx = nearest_covered(~covered, distances=True)
    source = idx[0].astype(np.int64) * width + idx[1]
    weight = _gauss(covered.astype(np.float32))
    return AtlasFill((height, width), texel_flat, covered, (~covered) & (dist <= FILL_RADIUS),
                     source, weight, chart, order, start)


def _gauss(image: np.ndarray) -> np.ndarray:
    """Gaussian over the two image axes, truncated at FILL_RADIUS."""
    return ndimage.gaussian_filter(image, FILL_SIGMA, truncate=FILL_RADIUS / FILL_SIGMA,
                                   axes=(0, 1), mode="constant")


def fill_atlas(values: np.ndarray, layout: AtlasFill) -> np.ndarray:
    """Scatter one map into the atlas and fill its empty texels (see the module docstring).

    values: float32 (N, 3). Returns float32 (H, W, 3), C-contiguous (OIDN's input).
    """
    image = np.zeros((*layout.shape, 3), np.float32)
    image.reshape(-1, 3)[layout.texel_flat] = values
    smooth = _gauss(image) / np.maximum(layout.weight, 1e-30)[..., None]
    filled = np.where(layout.near[..., None], smooth, smooth.reshape(-1, 3)[layout.source])
    return np.where(layout.covered[..., None], image, filled).astype(np.float32)


def _normalise(values: np.ndarray, layout: AtlasFill) -> tuple[np.ndarray, np.ndarray]:
    """Each chart divided by its mean over its texels and channels (see the module docstring).

    values: float32 (N, 3). Returns normalised float32 (N, 3) and scale float32 (N, 1), the
    chart mean, with normalised * scale == values up to rounding. A black chart gets scale 0 and
    normalised 1: its neighbours see a neutral level instead of an edge down to 0, and its
    result, times 0, is exactly 0.
    """
    total = np.bincount(layout.chart, weights=values.sum(axis=1, dtype=np.float64))
    mean = (total / (3 * np.bincount(layout.chart)))[layout.chart, None]
    normalised = np.divide(values, mean, out=np.ones_like(values), where=mean > 0)
    return normalised.astype(np.float32), mean.astype(np.float32)


def _clamp_to_chart_range(denoised: np.ndarray, noisy: np.ndarray, layout: AtlasFill) -> np.ndarray:
    """Clamp (N, 3) denoised values to the per-chart, per-channel range of the noisy ones."""
    sorted_noisy = noisy[layout.chart_order]
    counts = np.diff(np.r_[layout.chart_start, len(noisy)])
    lo = np.minimum.reduceat(sorted_noisy, layout.chart_start, axis=0).repeat(counts, axis=0)
    hi = np.maximum.reduceat(sorted_noisy, layout.chart_start, axis=0).repeat(counts, axis=0)
    out = np.empty_like(denoised)
    out[layout.chart_order] = np.clip(denoised[layout.chart_order], lo, hi)
    return out


def denoise_atlas(values: np.ndarray, texel_xy: np.ndarray, atlas_size, chart_id=None, *,
                  progress: bool = False) -> np.ndarray:
    """Denoise per-sample HDR values as atlas maps, three channels (one RGB map) at a time.

    values: float (N, C), C a multiple of 3, non-negative; texel_xy: int (N, 2) atlas pixel (x, y);
    atlas_size: (W, H); chart_id: int (N,) chart per sample, or None to derive it (`chart_labels`).
    Returns float32 (N, C). OIDN runs once per distinct map: an all-zero map stays zero, and a
    map equal to an earlier one (hq and lq often share their sampled light) reuses its result.
    """
    values = np.asarray(values)
    if values.ndim != 2 or values.shape[1] % 3 or len(values) != len(texel_xy):
        raise JaxlmError(f"denoise: values must be (N, 3k) matching texel_xy (N, 2), got "
                         f"{values.shape} and {np.shape(texel_xy)}")
    if not np.all(np.isfinite(values)):
        raise JaxlmError("denoise: values contain NaN or Inf")
    if np.any(values < 0):
        raise JaxlmError("denoise: values must be non-negative (HDR irradiance)")
    out = values.astype(np.float32)
    maps, same_as = [], {}
    for m in range(values.shape[1] // 3):
        columns = out[:, 3 * m:3 * m + 3]
        if not np.any(columns):
            continue
        twin = next((k for k in maps if np.array_equal(out[:, 3 * k:3 * k + 3], columns)), None)
        if twin is None:
            maps.append(m)
        else:
            same_as[m] = twin
    if not maps:
        return out
    if chart_id is None:
        chart_id = chart_labels(texel_xy, atlas_size)
    layout = plan_fill(texel_xy, atlas_size, chart_id)
    for m in tqdm(maps, desc="denoise", unit="map", disable=None if progress else True):
        noisy = out[:, 3 * m:3 * m + 3].copy()
        normalised, scale = _normalise(noisy, layout)
        image = pyoidn.denoise(fill_atlas(normalised, layout), filter_type="RTLightmap",
                               quality="high")
        denoised = image.reshape(-1, 3)[layout.texel_flat] * scale
        out[:, 3 * m:3 * m + 3] = _clamp_to_chart_range(denoised, noisy, layout)
    for m, twin in same_as.items():
        out[:, 3 * m:3 * m + 3] = out[:, 3 * twin:3 * twin + 3]
    return out


@numba.njit(parallel=True, cache=True)
def _atrous_level(values, n_guide, normal, chart, dark, lut, xy, width, step, sigma, power, out):
    """One a-trous level: out[i] = the normalised weighted mean of values over the 5x5 taps
    `step` texels apart around texel i, each weighted by the B3 spline, the normal stop and
    the range stop of the first n_guide RGB maps; taps off the atlas, empty, dark or in
    another chart count 0. Texel order and sums are fixed: the same bytes on any thread count."""
    n, c = values.shape
    height = lut.shape[0] // width
    for i in numba.prange(n):
        if dark[i]:
            for k in range(c):
                out[i, k] = values[i, k]
            continue
        acc = np.zeros(c)
        total = 0.0
        for dy in range(-2, 3):
            y = xy[i, 1] + dy * step
            if y < 0 or y >= height:
                continue
            for dx in range(-2, 3):
                x = xy[i, 0] + dx * step
                if x < 0 or x >= width:
                    continue
                j = lut[y * width + x]
                if j < 0 or dark[j] or chart[j] != chart[i]:
                    continue
                cos = normal[i, 0] * normal[j, 0] + normal[i, 1] * normal[j, 1] \
                    + normal[i, 2] * normal[j, 2]
                if cos <= 0.0:
                    continue
                worst = 0.0
                for m in range(n_guide):
                    gi = values[i, 3 * m] + values[i, 3 * m + 1] + values[i, 3 * m + 2]
                    gj = values[j, 3 * m] + values[j, 3 * m + 1] + values[j, 3 * m + 2]
                    if gi + gj > 0.0:
                        r = 2.0 * (gi - gj) / (sigma * (gi + gj))
                        worst = max(worst, r * r)
                w = _B3[dx + 2] * _B3[dy + 2] * cos ** power * np.exp(-0.5 * worst)
                total += w
                for k in range(c):
                    acc[k] += w * values[j, k]
        for k in range(c):
            out[i, k] = acc[k] / total


def smooth_charts(values: np.ndarray, n_guide: int, normal: np.ndarray, chart: np.ndarray,
                  texel_xy: np.ndarray, atlas_size, *, levels: int = SMOOTH_LEVELS,
                  sigma: float = SMOOTH_SIGMA, decay: float = SMOOTH_DECAY,
                  power: float = SMOOTH_NORMAL_POWER) -> np.ndarray:
    """Edge-aware smoothing within charts (an edge-avoiding a-trous wavelet filter, Dammertz
    et al. 2010): what OIDN leaves, ~1.5% noise at 64 samples, is still far above the merge
    rule's 1%, and lighting that is smooth in truth should come out smooth enough to merge.

    values: float (N, C), its first 3·n_guide columns RGB maps (non-negative) that steer the
    range stop, the rest (signed, e.g. direction vectors) smoothed with the same weights;
    normal: (N, 3) unit; chart: int (N,); texel_xy: int (N, 2); atlas_size: (W, H).
    Returns float32 (N, C). Every result is a convex combination of texels of its own chart
    (no leaks across charts, no new extremes); texels whose guide maps are all 0 (no sampled
    light) neither change nor contribute. The range stop compares each map's mean RGB
    relatively, 2|g_i - g_j| / (g_i + g_j) against sigma · decay^level, so a contact shadow or
    a light's edge stays sharp while differences at the noise level are averaged away.
    """
    width, height = int(atlas_size[0]), int(atlas_size[1])
    xy = np.ascontiguousarray(texel_xy, np.int64)
    lut = np.full(width * height, -1, np.int64)
    lut[xy[:, 1] * width + xy[:, 0]] = np.arange(len(xy))
    v = np.array(values, np.float32)                 # a private copy: the levels swap buffers
    dark = ~np.any(v[:, :3 * n_guide] > 0, axis=1)
    normal = np.ascontiguousarray(normal, np.float64)
    chart = np.ascontiguousarray(chart, np.int64)
    out = np.empty_like(v)
    for level in range(levels):
        _atrous_level(v, n_guide, normal, chart, dark, lut, xy, width, 1 << level,
                      sigma * decay ** level, power, out)
        v, out = out, v
    return v


def _smooth_stochastic(stochastic: np.ndarray, samples, chart: np.ndarray) -> np.ndarray:
    """smooth_charts on a bake's denoised stochastic part (N, 30) float32: its colour maps and
    its dir vectors (weighted by the dom luminance, so a texel's direction counts as much as its
    light, then renormalised), once per distinct config. samples: jaxlm.baker.types.Samples (normal,
    texel_xy, atlas_size); chart: int (N,). Returns float32 (N, 30)."""
    first = CONFIGS[0]
    distinct = [first] + [c for c in CONFIGS[1:]
                          if not np.array_equal(stochastic[:, config_columns(c)], stochastic[:, config_columns(first)])]
    columns = []
    for c in distinct:
        weight = stochastic[:, map_columns(c, "dom")].mean(axis=1, dtype=np.float64)[:, None]
        columns += [stochastic[:, map_columns(c, "dom", "b2")], stochastic[:, map_columns(c, "dir")] * weight]
    colour = np.concatenate(columns[0::2], axis=1)
    vectors = np.concatenate(columns[1::2], axis=1)
    smoothed = smooth_charts(np.concatenate([colour, vectors], axis=1), colour.shape[1] // 3,
                             samples.normal, chart, samples.texel_xy, samples.atlas_size)
    out = stochastic.copy()
    vector_start = colour.shape[1]
    for k, c in enumerate(distinct):
        out[:, map_columns(c, "dom", "b2")] = smoothed[:, 12 * k:12 * k + 12]
        out[:, map_columns(c, "dir")] = unit_or_zero(smoothed[:, vector_start + 3 * k:vector_start + 3 * k + 3])
    for c in CONFIGS:
        if c not in distinct:
            out[:, config_columns(c)] = out[:, config_columns(first)]
    return out


def denoise_lighting(lighting, samples, *, enabled: bool = True, smooth: bool = True,
                     progress: bool = True) -> np.ndarray:
    """The bake's texels with their stochastic part denoised.

    lighting: jaxlm.baker.lighting.Lighting (texels, delta: the exact part, stochastic: the sampled
    part or None, both float32 (N, 30)); samples: jaxlm.baker.types.Samples (texel_xy, atlas_size,
    normal, optional extra["chart"], the chart of each sample). smooth: run `smooth_charts`
    after OIDN. Returns lighting.texels itself when disabled or nothing was sampled (the
    denoiser does not run); else `combine(delta, denoised stochastic)`, float32 (N, 30), and
    records timings["denoise"] (with its parts "denoise.oidn", "denoise.smooth").
    """
    stochastic = lighting.stochastic
    if not enabled or stochastic is None or not np.any(stochastic[:, COLOUR_CHANNELS]):
        return lighting.texels
    t0 = time.perf_counter()
    chart = samples.extra.get("chart")
    if chart is None:
        chart = chart_labels(samples.texel_xy, samples.atlas_size)
    denoised = stochastic.copy()
    denoised[:, COLOUR_CHANNELS] = denoise_atlas(stochastic[:, COLOUR_CHANNELS], samples.texel_xy,
                                                 samples.atlas_size, chart, progress=progress)
    lighting.timings["denoise.oidn"] = time.perf_counter() - t0
    if smooth:
        denoised = _smooth_stochastic(denoised, samples, chart)
        lighting.timings["denoise.smooth"] = time.perf_counter() - t0 - lighting.timings["denoise.oidn"]
    # a texel that none of its samples' sampled light reached (under a box, inside a wall)
    # stays black: OIDN would lend it its neighbours' light (on the Cornell box, 162 of 168
    # such texels at 4096 samples)
    dark = ~np.any(stochastic[:, COLOUR_CHANNELS] > 0, axis=1)
    denoised[dark] = stochastic[dark]
    texels = combine(lighting.delta, denoised)
    lighting.timings["denoise"] = time.perf_counter() - t0
    return texels
