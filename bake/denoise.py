"""Denoise the stochastic part of a bake: noise-guided smoothing within charts, and Intel Open
Image Denoise's lightmap filter on the charts too small for it (see "Noise guidance" below).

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

Noise guidance (issue 15): the lighting stage measures each stochastic channel's standard error
(`Lighting.variance`, from independent rounds), and the denoiser moves a texel only as far as
its noise calls for:
(a) the estimate is pooled over the 5x5 texels around each one, within its chart and frame
    (`pool_variance`, as SVGF does): one texel's, from 4 rounds, is too rough to steer by;
(b) an edge-aware a-trous filter within each chart (`smooth_charts`, SVGF-like) averages
    texels whose difference is within `NOISE_STOP` standard errors (carried through its
    levels), and stops at chart borders, creases (normals) and larger differences: where the
    noise is low, real detail such as a contact shadow or a sky occlusion gradient is above it
    and stays. It averages the b maps in a form that does not turn with the RNM basis
    (`basis_free`: texture frames turn fast on curved meshes, at the poles of a sphere's
    mapping), the dom maps, and the sampled light's dir as dom-weighted vectors;
(c) OIDN runs only where the noise is unknown (one round) or the smoothing is off; then the
    smoothing stops at relative differences and leaves charts of fewer than `SMALL_CHART`
    texels to OIDN. With the noise known, OIDN before the smoothing made the objects of the
    Mitsuba cases worse, most on charts of a few texels (see `denoise_lighting`);
(d) every denoised colour channel is clamped to its noisy value ± `CLAMP_SE` standard errors
    (and >= 0), and a map whose relative standard error (of its RGB sum, against the texel's
    exact + sampled light) is at or below the noise target (`bake.noise_target`, else
    `KEEP_REL_SE`) keeps its noisy value, and its dir too for a dom map.
Measured on the Mitsuba cases at 64 samples, objects' texels (median / p90 error): curved,
OIDN then the smoothing with fixed relative stops and per-texel variance 5.35% / 21.2%, this
4.22% / 18.2%; cluttered (contact shadows, small charts) 4.26% / 25.8% and 3.18% / 18.6%
(tests/bake/test_denoise_mitsuba.py).

Only sampled effects are denoised (sky, rect lights, indirect: `Lighting.stochastic`); delta
lights are exact (`Lighting.delta`) and are recombined untouched by the lighting stage's own
`combine` (b maps add; dom/dir from the stronger part). A chart of one texel, or a few, is
left nearly as noisy as it came: there is nothing around it in the atlas to average with.

Memory (issue 16): after OIDN (which, where it runs, sees the whole atlas), the denoiser works
on bands of `BAND_TEXELS` texels' atlas rows, each read with `HALO_ROWS` rows above and below:
the reach of the variance pooling and the a-trous levels, so a band's texels come out as the
same bytes as from the whole atlas at once (tests/bake/test_denoise_noise.py). Its working
memory is then that of a band, not of the atlas (benchmarks/denoise_bands.py); what does grow
with the atlas is its output and the per-texel noise report (~0.2 kB a texel).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numba
import numpy as np
import pyoidn
from scipy import ndimage
from tqdm import tqdm

from jaxlm.baker.lighting import combine
from jaxlm.contracts.arrays import nearest_covered, unit_or_zero
from jaxlm.contracts.baked import NOISE_MAPS
from jaxlm.contracts.channels import CHANNELS, CONFIGS, config_columns, map_columns
from jaxlm.contracts.errors import JaxlmError

# dom, b0, b1, b2 of each config; the dir channels stay as baked (unit vectors, not HDR colour)
COLOUR_CHANNELS = np.array([c for c, name in enumerate(CHANNELS) if ".dir." not in name])
FILL_SIGMA = 2.0    # Gaussian of the dilation, in texels
FILL_RADIUS = 6     # its truncation
# The edge-aware smoothing (`smooth_charts`). Its relative range stop (where the noise is
# unknown, after OIDN) was chosen on a 21k-texel monastery crop against its 4096-sample bake: at
# 64 samples it tripled the merge reduction (11% -> 31%) and lowered the median error against
# that bake (1.22% -> 1.07%); wider or more lenient settings merge more but err more (sigma 0.3:
# 40%, 1.5%)
SMOOTH_LEVELS = 4        # a-trous levels: steps 1, 2, 4, 8 texels, a reach of 2 (2^L - 1) = 30
SMOOTH_SIGMA = 0.1       # relative range stop: relative luminance difference of a map, per level ...
SMOOTH_DECAY = 0.5       # ... times this at each level
SMOOTH_NORMAL_POWER = 16.0   # normal stop: weight (n_i . n_j)^power; the basis stop likewise
# (64 before: on the curved Mitsuba case at 64 samples the objects' p90 error 21.8%, at 16 18.6%)
NOISE_STOP = 2.0     # range stop on noise: weight exp(-d² / (2 NOISE_STOP² (var_i + var_j)))
CLAMP_SE = 2.0       # a denoised value stays within its noisy value ± CLAMP_SE standard errors
# (the "a few": on the Mitsuba cases at 64 samples 1.5 and 3 err about as much)
KEEP_REL_SE = 0.01   # default noise target: a map this quiet is kept as sampled (the merge rule's 1%)
SMALL_CHART = 16     # after OIDN, charts of fewer texels are not smoothed (left to OIDN)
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


@numba.njit(cache=True, inline="always")
def _alike(normal, basis, i, j):
    """The smallest cosine between texels i and j of their normals (N, 3) and of each of their
    RNM basis normals (N, 3, 3): 1 for the same frame, <= 0 for one turned by 90 degrees or more."""
    cos = normal[i, 0] * normal[j, 0] + normal[i, 1] * normal[j, 1] + normal[i, 2] * normal[j, 2]
    for k in range(3):
        cos = min(cos, basis[i, k, 0] * basis[j, k, 0] + basis[i, k, 1] * basis[j, k, 1]
                  + basis[i, k, 2] * basis[j, k, 2])
    return cos


@numba.njit(nogil=True, cache=True, inline="always")
def _tap(lut, xy, width, height, i, dx, dy, dark, chart):
    """The texel at atlas offset (dx, dy) from texel i that the 5x5 filters may read: -1 when
    that pixel is off the atlas or empty, or its texel is dark or in another chart."""
    x, y = xy[i, 0] + dx, xy[i, 1] + dy
    if x < 0 or x >= width or y < 0 or y >= height:
        return -1
    j = lut[y * width + x]
    if j < 0 or dark[j] or chart[j] != chart[i]:
        return -1
    return j


SCRATCH_TEXELS = 1024   # texels per task of the compiled filters: each task allocates its sums once


@numba.njit(parallel=True, nogil=True, cache=True)
def _atrous_level(values, var, n_guide, normal, basis, chart, dark, lut, xy, width, step, sigma,
                  power, noise_stop, out, var_out):
    """One a-trous level: out[i] = the normalised weighted mean of values over the 5x5 taps
    `step` texels apart around texel i, each weighted by the B3 spline, the normal and basis
    stops and the range stop of the first n_guide RGB maps (against the noise var (N, n_guide)
    of each map's RGB sum, relative where a pair's noise is unknown: inf); var_out[i] = Σ w² var_j / (Σ w)², the variance
    carried through (texels taken as independent). Taps off the atlas, empty, dark or in
    another chart count 0. Texel order and sums are fixed: the same bytes on any thread count."""
    n, c = values.shape
    height = lut.shape[0] // width
    guide = np.empty((n, n_guide), values.dtype)   # each guide map's RGB sum, once per texel
    for i in numba.prange(n):
        for m in range(n_guide):
            guide[i, m] = values[i, 3 * m] + values[i, 3 * m + 1] + values[i, 3 * m + 2]
    for task in numba.prange((n + SCRATCH_TEXELS - 1) // SCRATCH_TEXELS):
        acc = np.empty(c)
        acc_var = np.empty(n_guide)
        for i in range(task * SCRATCH_TEXELS, min(n, (task + 1) * SCRATCH_TEXELS)):
            if dark[i]:
                for k in range(c):
                    out[i, k] = values[i, k]
                for m in range(n_guide):
                    var_out[i, m] = var[i, m]
                continue
            acc[:] = 0.0
            acc_var[:] = 0.0
            total = 0.0
            for dy in range(-2, 3):
                for dx in range(-2, 3):
                    j = _tap(lut, xy, width, height, i, dx * step, dy * step, dark, chart)
                    if j < 0:
                        continue
                    cos = _alike(normal, basis, i, j)
                    if cos <= 0.0:
                        continue
                    worst = 0.0
                    for m in range(n_guide):
                        gi, gj = guide[i, m], guide[j, m]
                        spread = var[i, m] + var[j, m]
                        if not spread < np.inf:          # noise unknown: the relative stop
                            if gi + gj > 0.0:
                                r = 2.0 * (gi - gj) / (sigma * (gi + gj))
                                worst = max(worst, r * r)
                        elif gi != gj:
                            worst = max(worst, (gi - gj) ** 2 / (noise_stop ** 2 * spread)
                                        if spread > 0.0 else np.inf)
                    w = _B3[dx + 2] * _B3[dy + 2] * cos ** power * np.exp(-0.5 * worst)
                    if w <= 0.0:
                        continue
                    total += w
                    for k in range(c):
                        acc[k] += w * values[j, k]
                    for m in range(n_guide):
                        acc_var[m] += w * w * var[j, m]
            for k in range(c):
                out[i, k] = acc[k] / total
            for m in range(n_guide):
                var_out[i, m] = acc_var[m] / (total * total)


@numba.njit(parallel=True, nogil=True, cache=True)
def _pool_level(var, normal, basis, chart, dark, lut, xy, width, power, out):
    """out[i] = the weighted mean of var (N, C) over the 5x5 texels around texel i, each weighted
    by the B3 spline and (`_alike`)^power; taps off the atlas, empty, dark or in another chart
    count 0, and dark texels keep their own. Fixed order: the same bytes on any thread count."""
    n, c = var.shape
    height = lut.shape[0] // width
    for task in numba.prange((n + SCRATCH_TEXELS - 1) // SCRATCH_TEXELS):
        acc = np.empty(c)
        for i in range(task * SCRATCH_TEXELS, min(n, (task + 1) * SCRATCH_TEXELS)):
            if dark[i]:
                for k in range(c):
                    out[i, k] = var[i, k]
                continue
            acc[:] = 0.0
            total = 0.0
            for dy in range(-2, 3):
                for dx in range(-2, 3):
                    j = _tap(lut, xy, width, height, i, dx, dy, dark, chart)
                    if j < 0:
                        continue
                    cos = _alike(normal, basis, i, j)
                    if cos <= 0.0:
                        continue
                    w = _B3[dx + 2] * _B3[dy + 2] * cos ** power
                    total += w
                    for k in range(c):
                        acc[k] += w * var[j, k]
            for k in range(c):
                out[i, k] = acc[k] / total


def _atlas_lut(xy: np.ndarray, atlas_size) -> np.ndarray:
    """int64 (W·H,) the sample at each flat atlas pixel, -1 where none; xy: int64 (N, 2)."""
    width, height = int(atlas_size[0]), int(atlas_size[1])
    lut = np.full(width * height, -1, np.int64)
    lut[xy[:, 1] * width + xy[:, 0]] = np.arange(len(xy))
    return lut


def pool_variance(variance: np.ndarray, lit: np.ndarray, normal: np.ndarray, chart: np.ndarray,
                  texel_xy: np.ndarray, atlas_size, *, basis: np.ndarray | None = None,
                  power: float = SMOOTH_NORMAL_POWER) -> np.ndarray:
    """Each lit texel's noise variance averaged with its neighbours' (as SVGF does), or its own
    where that is larger: from 4 rounds one texel's estimate has 3 degrees of freedom, so its
    standard error comes out at half the true one or less for ~1 texel in 7 (chi-square), and a
    clamp to a few standard errors then pins that texel at its noisy value: a speckle. Averaged
    over the 5x5 texels around it of its own chart and frame (B3 spline times the normal and
    basis stop of `smooth_charts`), it has tens; a texel whose own rounds disagree far more
    than its neighbours' (a firefly) keeps its own, so that it can move as far as its noise.

    variance: float (N, C) per-channel variances; lit: bool (N,) texels with sampled light (the
    others neither change nor contribute); normal: (N, 3); chart: int (N,); texel_xy: int (N, 2);
    atlas_size: (W, H); basis: (N, 3, 3) or None (no basis stop). Returns float32 (N, C).
    """
    xy = np.ascontiguousarray(texel_xy, np.int64)
    if basis is None:
        basis = np.broadcast_to(np.eye(3), (len(xy), 3, 3))
    var = np.ascontiguousarray(variance, np.float64)
    out = np.empty_like(var)
    _pool_level(var, np.ascontiguousarray(normal, np.float64), np.ascontiguousarray(basis, np.float64),
                np.ascontiguousarray(chart, np.int64), ~np.asarray(lit, bool), _atlas_lut(xy, atlas_size),
                xy, int(atlas_size[0]), power, out)
    return np.maximum(out, var).astype(np.float32)


def chart_sizes(chart: np.ndarray) -> np.ndarray:
    """int64 (N,) the number of texels in each texel's chart; chart: int (N,) any labels."""
    _, chart_index, count = np.unique(chart, return_inverse=True, return_counts=True)
    return count[chart_index.reshape(-1)]


def smooth_charts(values: np.ndarray, n_guide: int, normal: np.ndarray, chart: np.ndarray,
                  texel_xy: np.ndarray, atlas_size, *, variance: np.ndarray | None = None,
                  basis: np.ndarray | None = None, levels: int = SMOOTH_LEVELS,
                  sigma: float = SMOOTH_SIGMA, decay: float = SMOOTH_DECAY,
                  power: float = SMOOTH_NORMAL_POWER, noise_stop: float = NOISE_STOP,
                  small_chart: int = SMALL_CHART,
                  chart_size: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Edge-aware smoothing within charts (an edge-avoiding a-trous wavelet filter, Dammertz
    et al. 2010): what OIDN leaves, ~1.5% noise at 64 samples, is still far above the merge
    rule's 1%, and lighting that is smooth in truth should come out smooth enough to merge.

    values: float (N, C), its first 3·n_guide columns RGB maps (non-negative) that steer the
    range stop, the rest (signed, e.g. direction vectors) smoothed with the same weights;
    normal: (N, 3) unit; chart: int (N,); texel_xy: int (N, 2); atlas_size: (W, H);
    variance: float (N, n_guide) the noise variance of each guide map's RGB sum (None: unknown,
    no noise stop); basis: float (N, 3, 3) the RNM basis (None: no basis stop).
    Returns (float32 (N, C) smoothed values, float32 (N, n_guide) the variance carried
    through the levels). Every result is a convex combination of texels of its own chart
    (no leaks across charts, no new extremes); texels whose guide maps are all 0 (no sampled
    light) or whose chart has fewer than small_chart texels neither change nor contribute
    (chart_size: int (N,) the texel count of each texel's chart; None: counted from chart, which
    is right only when values hold the whole atlas).
    The range stop compares each map's RGB sum against the noise, |g_i - g_j| against
    noise_stop·sqrt(var_i + var_j) with the variance carried through the levels (as SVGF does),
    so a contact shadow or a light's edge stays sharp while differences at the noise level are
    averaged away; where the noise of a pair is unknown (inf) it compares relatively,
    2|g_i - g_j| / (g_i + g_j) against sigma · decay^level.
    """
    xy = np.ascontiguousarray(texel_xy, np.int64)
    lut = _atlas_lut(xy, atlas_size)
    width = int(atlas_size[0])
    v = np.array(values, np.float32)                 # a private copy: the levels swap buffers
    chart = np.ascontiguousarray(chart, np.int64)
    if chart_size is None:
        chart_size = chart_sizes(chart)
    dark = ~np.any(v[:, :3 * n_guide] > 0, axis=1) | (chart_size < small_chart)
    normal = np.ascontiguousarray(normal, np.float64)
    if basis is None:                                # every texel's basis: the stop never acts
        basis = np.broadcast_to(np.eye(3), (len(v), 3, 3))
    basis = np.ascontiguousarray(basis, np.float64)
    var = (np.full((len(v), n_guide), np.inf) if variance is None
           else np.array(variance, np.float64).reshape(len(v), n_guide))
    out, var_out = np.empty_like(v), np.empty_like(var)
    for level in range(levels):
        _atrous_level(v, var, n_guide, normal, basis, chart, dark, lut, xy, width, 1 << level,
                      sigma * decay ** level, power, noise_stop, out, var_out)
        v, out = out, v
        var, var_out = var_out, var
    return v, var.astype(np.float32)


def map_stderr(variance: np.ndarray) -> np.ndarray:
    """(N, 8) float64 standard error of each colour map's RGB sum (the COLOUR_CHANNELS maps in
    order: dom, b0, b1, b2 per config) from per-channel variances (N, 30) float: the sum of the
    channels' standard errors (exact for one light colour, an upper bound otherwise)."""
    se = np.sqrt(np.asarray(variance, np.float64)[:, COLOUR_CHANNELS])
    return se.reshape(len(se), -1, 3).sum(axis=2)


def basis_tangents(basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tangential unit parts u (N, 3, 3) of orthonormal RNM bases (N, 3, 3) (b_k = n/√3 +
    √(2/3) u_k, Σ u_k = 0) and their normal n = Σ b_k / √3 (N, 3), float64."""
    basis = np.asarray(basis, np.float64)
    n = basis.sum(axis=1) / np.sqrt(3.0)
    return (basis - n[:, None, :] / np.sqrt(3.0)) / np.sqrt(2.0 / 3.0), n


def basis_free(b: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The three b maps (N, 3 lobes, 3 RGB) as a level s = mean_k b_k (N, 3 RGB) and a world
    tangent vector g = (2/3) Σ_k b_k u_k (N, 3 RGB, 3 xyz), so that b_k = s + g·u_k exactly: a
    form that does not turn with the basis (u: `basis_tangents`). float64."""
    b, u = np.ascontiguousarray(b, np.float64), np.ascontiguousarray(u, np.float64)
    g = np.empty((len(b), 3, 3))
    _basis_free(b, u, g)
    return b.mean(axis=1), g


def basis_bound(s: np.ndarray, g: np.ndarray, u: np.ndarray, n: np.ndarray) -> np.ndarray:
    """`basis_free` undone at a texel's own basis (u, n: `basis_tangents`), g first projected
    onto its tangent plane: (N, 3 lobes, 3 RGB) float64."""
    out = np.empty((len(s), 3, 3))
    _basis_bound(np.ascontiguousarray(s, np.float64), np.ascontiguousarray(g, np.float64),
                 np.ascontiguousarray(u, np.float64), np.ascontiguousarray(n, np.float64), out)
    return out


# `basis_free` and `basis_bound`'s sums as compiled loops (numpy's einsum on 3x3 blocks took
# ~1.5 s per million texels, about a quarter of the denoiser); the same order of additions
@numba.njit(parallel=True, nogil=True, cache=True)
def _basis_free(b, u, g):
    """g[i, c, x] = (2/3) Σ_k b[i, k, c] u[i, k, x]; all (N, 3, 3) float64."""
    for i in numba.prange(b.shape[0]):
        for c in range(3):
            for x in range(3):
                g[i, c, x] = (2.0 / 3.0) * ((b[i, 0, c] * u[i, 0, x] + b[i, 1, c] * u[i, 1, x])
                                            + b[i, 2, c] * u[i, 2, x])


@numba.njit(parallel=True, nogil=True, cache=True)
def _basis_bound(s, g, u, n, out):
    """out[i, k, c] = s[i, c] + Σ_x (g[i, c, x] - (g[i, c] · n[i]) n[i, x]) u[i, k, x]; s, n
    (N, 3), g, u, out (N, 3, 3) float64."""
    for i in numba.prange(s.shape[0]):
        for c in range(3):
            along = (g[i, c, 0] * n[i, 0] + g[i, c, 1] * n[i, 1]) + g[i, c, 2] * n[i, 2]
            t0, t1, t2 = g[i, c, 0] - along * n[i, 0], g[i, c, 1] - along * n[i, 1], g[i, c, 2] - along * n[i, 2]
            for k in range(3):
                out[i, k, c] = s[i, c] + ((t0 * u[i, k, 0] + t1 * u[i, k, 1]) + t2 * u[i, k, 2])


def distinct_configs(stochastic: np.ndarray) -> list[str]:
    """The configs (CONFIGS order) whose columns of stochastic (N, 30) differ from every earlier
    one's (hq and lq often share their sampled light): the first always."""
    first = CONFIGS[0]
    return [first] + [c for c in CONFIGS[1:]
                      if not np.array_equal(stochastic[:, config_columns(c)], stochastic[:, config_columns(first)])]


def _smooth_stochastic(stochastic: np.ndarray, map_var: np.ndarray, samples, chart: np.ndarray,
                       chart_size: np.ndarray, distinct: list[str],
                       small_chart: int) -> tuple[np.ndarray, np.ndarray]:
    """smooth_charts on a bake's sampled part (N, 30) float32, once per distinct config: its dom
    maps, its b maps in `basis_free` form (so that texels whose RNM bases turn against each
    other, as texture frames do on curved meshes, still average the same light; the normal stop
    stays) and its dir vectors (weighted by the dom luminance, so a texel's direction counts as
    much as its light, then renormalised); guided by dom and s and their noise variance (from
    map_var (N, 8) float64, each colour map's `map_stderr` squared; s's as if its three lobes'
    noise were fully correlated: they share their rays). samples: jaxlm.baker.types.Samples (normal, basis, texel_xy,
    atlas_size); chart: int (N,); chart_size: int (N,) its chart's texels in the whole atlas;
    distinct: `distinct_configs` of the whole atlas (the others copy the first's result);
    small_chart: charts of fewer texels are left alone. Returns
    float32 (N, 30) and the variance of each colour map's RGB sum carried through the
    smoothing, float32 (N, 8) (maps as in `map_stderr`; a b map's scaled as its s)."""
    first = CONFIGS[0]
    u, n = basis_tangents(samples.basis)
    guides, rest, guide_var = [], [], []
    for c in distinct:
        level, tangent = basis_free(stochastic[:, map_columns(c, "b0", "b2")].astype(np.float64).reshape(-1, 3, 3), u)
        dom = stochastic[:, map_columns(c, "dom")]
        weight = dom.mean(axis=1, dtype=np.float64)[:, None]
        own = map_var[:, 4 * CONFIGS.index(c):4 * CONFIGS.index(c) + 4]
        guides += [dom, level]
        rest += [tangent.reshape(-1, 9), stochastic[:, map_columns(c, "dir")] * weight]
        guide_var += [own[:, 0], np.sqrt(own[:, 1:]).mean(axis=1) ** 2]
    smoothed, carried = smooth_charts(np.concatenate(guides + rest, axis=1), len(guides), samples.normal,
                                      chart, samples.texel_xy, samples.atlas_size,
                                      variance=np.stack(guide_var, axis=1), small_chart=small_chart,
                                      chart_size=chart_size)
    out = stochastic.copy()
    out_var = np.empty((len(out), 4 * len(CONFIGS)), np.float32)
    for k, c in enumerate(distinct):
        dom, level = smoothed[:, 6 * k:6 * k + 3], smoothed[:, 6 * k + 3:6 * k + 6]
        at = 6 * len(distinct) + 12 * k
        tangent, vector = smoothed[:, at:at + 9].reshape(-1, 3, 3), smoothed[:, at + 9:at + 12]
        out[:, map_columns(c, "dom")] = dom
        out[:, map_columns(c, "b0", "b2")] = basis_bound(level.astype(np.float64), tangent.astype(np.float64),
                                                         u, n).reshape(-1, 9)
        out[:, map_columns(c, "dir")] = unit_or_zero(vector)
        m = 4 * CONFIGS.index(c)
        known = guide_var[2 * k + 1]
        shrink = np.divide(carried[:, 2 * k + 1], known, out=np.ones(len(out)),
                           where=(known > 0) & (known < np.inf))
        out_var[:, m] = carried[:, 2 * k]
        out_var[:, m + 1:m + 4] = map_var[:, m + 1:m + 4] * shrink[:, None]
    for c in CONFIGS:
        if c not in distinct:
            out[:, config_columns(c)] = out[:, config_columns(first)]
            out_var[:, 4 * CONFIGS.index(c):4 * CONFIGS.index(c) + 4] = out_var[:, :4]
    return out, out_var


# Per config, its dom map's index among the colour maps (`map_stderr`'s order) and the first of
# its dir channels (the finishing kernel's view of jaxlm.contracts.channels)
DOM_MAP = np.array([list(COLOUR_CHANNELS[::3]).index(map_columns(c, "dom").start) for c in CONFIGS])
DIR_START = np.array([map_columns(c, "dir").start for c in CONFIGS])


def clamp_to_noise(denoised: np.ndarray, noisy: np.ndarray, variance: np.ndarray,
                   k: float = CLAMP_SE) -> np.ndarray:
    """The colour channels of denoised (N, 30) float32 clamped to noisy ± k·sqrt(variance) and
    to >= 0 (noisy, variance: (N, 30)), in float64; the dir channels as they are. Returns float32
    (N, 30)."""
    out = np.array(denoised, np.float32)
    _clamp(out, np.ascontiguousarray(noisy), np.ascontiguousarray(variance), COLOUR_CHANNELS, float(k))
    return out


@numba.njit(parallel=True, nogil=True, cache=True)
def _clamp(out, noisy, variance, colour, k):
    """`clamp_to_noise` in place on out (N, 30) float32; colour: the colour channels (24,)."""
    for i in numba.prange(out.shape[0]):
        for c in colour:
            x = np.float64(noisy[i, c])
            reach = k * math.sqrt(np.float64(variance[i, c]))
            out[i, c] = min(max(np.float64(out[i, c]), max(x - reach, 0.0)), x + reach)


@numba.njit(nogil=True, cache=True, inline="always")
def _relative(se, total):
    """se / total; 0 where both are 0, inf where only se is."""
    if total > 0.0:
        return se / total
    return math.inf if se > 0.0 else 0.0


@numba.njit(parallel=True, nogil=True, cache=True)
def _finish(denoised, noisy, delta, map_se, carried, dark, noise_target, colour, dom_map,
            dir_start, before, after, quiet, lit):
    """The per-texel end of a band (`_denoise_band`), in place on denoised (k, 30) float32:
    each colour map (colour (24,): map m is channels colour[3m:3m + 3]) whose relative standard
    error map_se / level is at or below noise_target is set back to noisy, with a quiet dom
    map its config's dir too (dom_map (C,): its index among the maps, dir_start (C,): the first
    dir channel); a dark texel (dark (k,) bool) gets noisy whole; a colour channel that noisy
    has at 0 stays 0. level: the RGB sum of each map of delta + noisy (float64). Writes before, after (k, 8) float64 (after:
    sqrt(carried) relative, or before where quiet), quiet and lit (level > 0) (k, 8) bool."""
    n_maps = colour.shape[0] // 3
    for i in numba.prange(denoised.shape[0]):
        for m in range(n_maps):
            a, b, c = colour[3 * m], colour[3 * m + 1], colour[3 * m + 2]
            level = ((np.float64(delta[i, a]) + np.float64(noisy[i, a]))
                     + (np.float64(delta[i, b]) + np.float64(noisy[i, b])))
            level = level + (np.float64(delta[i, c]) + np.float64(noisy[i, c]))
            rel = _relative(map_se[i, m], level)
            before[i, m] = rel
            quiet[i, m] = rel <= noise_target
            lit[i, m] = level > 0.0
            after[i, m] = rel if quiet[i, m] else _relative(math.sqrt(np.float64(carried[i, m])), level)
            if quiet[i, m]:
                for ch in (a, b, c):
                    denoised[i, ch] = noisy[i, ch]
        for ci in range(dom_map.shape[0]):
            if quiet[i, dom_map[ci]]:
                for ch in range(dir_start[ci], dir_start[ci] + 3):
                    denoised[i, ch] = noisy[i, ch]
        if dark[i]:
            for ch in range(denoised.shape[1]):
                denoised[i, ch] = noisy[i, ch]
        for ch in colour:
            if noisy[i, ch] == 0.0:
                denoised[i, ch] = 0.0


REL_SE_CAP = 1e6   # relative standard errors above this are reported as this


@dataclass(frozen=True)
class NoiseReport:
    """The estimated noise of each colour map (`map_stderr`'s order, names "hq.dom" ...):
    median and 90th percentile over lit texels with a measured noise of the relative standard
    error (NaN where none was: fewer than two rounds), before
    denoising (from the rounds) and after (carried through the smoothing; OIDN's own reduction
    not counted, the clamps and kept maps are), float64 (8,) each; kept: share of lit texels per
    map left as sampled."""

    maps: tuple[str, ...]
    before: np.ndarray
    after: np.ndarray
    kept: np.ndarray

    @classmethod
    def of(cls, before: np.ndarray, after: np.ndarray, quiet: np.ndarray, lit: np.ndarray) -> "NoiseReport":
        """From relative standard errors before/after (N, 8), quiet and lit (N, 8) bool."""
        def stats(rel):                      # NaN where not measured (one round: inf)
            known = lit & np.isfinite(rel)
            rel = np.minimum(rel, REL_SE_CAP)  # near-black texels: huge ratios overflow percentile's lerp
            return np.array([np.percentile(rel[known[:, m], m], [50, 90]) if known[:, m].any()
                             else (np.nan, np.nan) for m in range(rel.shape[1])])
        kept = np.array([quiet[lit[:, m], m].mean() if lit[:, m].any() else np.nan
                         for m in range(quiet.shape[1])])
        return cls(NOISE_MAPS, stats(before), stats(after), kept)

    def table(self) -> np.ndarray:
        """float32 (8, 5): baked.npz's `noise` (columns jaxlm.contracts.baked.NOISE_STATS)."""
        return np.column_stack([self.before, self.after, self.kept]).astype(np.float32)

    def lines(self) -> list[str]:
        """One line per map: relative standard error median / p90 before -> after, share kept."""
        return [f"  {name:<8} rel. s.e. median {b[0]:7.2%}  p90 {b[1]:7.2%}  ->  median {a[0]:7.2%}"
                f"  p90 {a[1]:7.2%}  ({k:.0%} kept as sampled)"
                for name, b, a, k in zip(self.maps, self.before, self.after, self.kept)]


BAND_TEXELS = 1 << 18   # texels per band of atlas rows the denoiser works on (plus its halo):
# ~2.3 kB of working memory each, ~0.9 GB with a 3500-texel-wide atlas's halo
# Rows beyond a band that its results read: the variance pooling's 5x5 (2 rows), then the
# a-trous levels' 5x5 taps 1, 2, 4, ... rows apart (2 (2^L - 1) rows)
HALO_ROWS = 2 + 2 * (2 ** SMOOTH_LEVELS - 1)


def row_bands(texel_y: np.ndarray, height: int, band_texels: int) -> list[tuple[int, int]]:
    """Consecutive atlas row ranges [y0, y1) covering 0..height, each holding about band_texels
    of the samples (at least one row each; texel_y: int (N,) each sample's row)."""
    count = np.cumsum(np.bincount(texel_y, minlength=height))
    cuts = np.searchsorted(count, np.arange(band_texels, count[-1], band_texels), side="right")
    edges = np.unique(np.r_[0, np.minimum(cuts, height), height])
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def denoise_lighting(lighting, samples, *, enabled: bool = True, smooth: bool = True,
                     progress: bool = True, noise_target: float | None = None,
                     band_texels: int = BAND_TEXELS) -> np.ndarray:
    """The bake's texels with their stochastic part denoised, guided by its measured noise.

    lighting: jaxlm.baker.lighting.Lighting (texels, delta: the exact part, stochastic: the sampled
    part or None, both float32 (N, 30), variance (N, 30) or None; None or inf anywhere (one
    round): unknown, no noise guidance);
    samples: jaxlm.baker.types.Samples (texel_xy, atlas_size, normal, basis, optional
    extra["chart"], the chart of each sample). smooth: run `smooth_charts` (off: OIDN alone).
    noise_target: relative standard error at or below which a map is kept as sampled (None:
    KEEP_REL_SE). Returns lighting.texels itself when disabled or nothing was sampled (the
    denoiser does not run); else `combine(delta, denoised stochastic)`, float32 (N, 30), and
    records timings["denoise"] (with its parts "denoise.noise": the pooled variance,
    "denoise.oidn" when OIDN ran, "denoise.smooth") and
    lighting.noise (a NoiseReport).

    Memory: the pooling and smoothing run on bands of band_texels texels' atlas rows, each with
    HALO_ROWS rows above and below (everything a band's results read), so their working memory
    does not grow with the atlas, and the result is the same bytes whatever band_texels (tested).
    OIDN, where it runs, sees the whole atlas (`denoise_atlas`).
    """
    stochastic = lighting.stochastic
    if not enabled or stochastic is None or not np.any(stochastic[:, COLOUR_CHANNELS]):
        return lighting.texels
    t0 = time.perf_counter()
    chart = samples.extra.get("chart")
    if chart is None:
        chart = chart_labels(samples.texel_xy, samples.atlas_size)
    known = lighting.variance is not None and bool(np.isfinite(lighting.variance[:, COLOUR_CHANNELS]).all())
    guided = smooth and known
    # OIDN only where the noise-guided smoothing cannot run (noise unknown, or smoothing off):
    # before that smoothing, on the curved Mitsuba case at 64 samples, it raised the objects'
    # p90 error from 18.5% to 20.8%, and on the cluttered case's charts of 4-7 texels from
    # 26% (raw) to 42%
    oidn = None
    if not guided:
        t1 = time.perf_counter()
        oidn = stochastic.copy()
        oidn[:, COLOUR_CHANNELS] = denoise_atlas(stochastic[:, COLOUR_CHANNELS], samples.texel_xy,
                                                 samples.atlas_size, chart, progress=progress)
        lighting.timings["denoise.oidn"] = time.perf_counter() - t1
    job = _Job(lighting, samples, np.asarray(chart), chart_sizes(chart) if smooth else None,
               distinct_configs(stochastic if oidn is None else oidn), oidn, known, guided, smooth,
               KEEP_REL_SE if noise_target is None else noise_target)
    n = len(stochastic)
    texels = np.empty_like(stochastic)
    before, after = np.empty((n, 8), np.float32), np.empty((n, 8), np.float32)   # as NoiseReport stores them
    quiet, lit = np.empty((n, 8), bool), np.empty((n, 8), bool)
    y = np.asarray(samples.texel_xy[:, 1], np.int64)
    by_row = np.argsort(y, kind="stable")
    row_start = np.searchsorted(y[by_row], np.arange(samples.atlas_size[1] + 1))
    halo = HALO_ROWS if smooth else 2
    bands = row_bands(y, int(samples.atlas_size[1]), band_texels)
    for y0, y1 in tqdm(bands, desc="denoise", unit="band", disable=None if progress and len(bands) > 1 else True):
        lo, hi = max(y0 - halo, 0), min(y1 + halo, int(samples.atlas_size[1]))
        idx = np.sort(by_row[row_start[lo]:row_start[hi]])
        core = (y[idx] >= y0) & (y[idx] < y1)
        if not core.any():                   # empty rows at the atlas's top
            continue
        band = _denoise_band(job, idx, lo, hi - lo, core)
        for into, part in zip((texels, before, after, quiet, lit), band):
            into[idx[core]] = part
    lighting.timings["denoise.noise"] = job.timings["noise"]
    if smooth:
        lighting.timings["denoise.smooth"] = job.timings["smooth"] + job.timings["clamp"]
    else:
        lighting.timings["denoise.oidn"] += job.timings["clamp"]
    lighting.noise = NoiseReport.of(before, after, quiet, lit)
    lighting.timings["denoise"] = time.perf_counter() - t0
    return texels


@dataclass
class _Job:
    """What every band of one `denoise_lighting` call shares (its arguments, and the decisions
    taken on the whole atlas: chart sizes, distinct configs, OIDN's result (N, 30) or None),
    and the seconds its bands spent per part."""

    lighting: object
    samples: object
    chart: np.ndarray
    chart_size: np.ndarray | None
    distinct: list[str]
    oidn: np.ndarray | None
    known: bool
    guided: bool
    smooth: bool
    noise_target: float
    timings: dict[str, float] = field(default_factory=lambda: {"noise": 0.0, "smooth": 0.0, "clamp": 0.0})


def _denoise_band(job: _Job, idx: np.ndarray, row0: int, rows: int, core: np.ndarray):
    """`denoise_lighting`'s per-texel work on the samples idx (m,) int64, which lie in atlas rows
    row0 .. row0 + rows - 1 (a band and its halo), for those of them that core (m,) bool marks
    (the band: at least HALO_ROWS rows inside the edges of idx's rows, or at the atlas's):
    returns for them texels float32 (k, 30), the relative standard errors before and after
    float64 (k, 8), quiet and lit bool (k, 8) (`NoiseReport.of`). The halo is only read by
    the pooling and the smoothing; all else is per texel and runs on the band alone."""
    lighting, t0 = job.lighting, time.perf_counter()
    stochastic = lighting.stochastic[idx]
    xy = np.asarray(job.samples.texel_xy[idx], np.int64) - np.array([0, row0])
    samples = SimpleNamespace(normal=job.samples.normal[idx], basis=job.samples.basis[idx], texel_xy=xy,
                              atlas_size=(int(job.samples.atlas_size[0]), rows))   # what the band's steps read
    chart = job.chart[idx]
    dark = ~np.any(stochastic[:, COLOUR_CHANNELS] > 0, axis=1)
    if not job.known:                        # None, or inf: one round ran
        variance = np.full(stochastic.shape, np.inf, np.float32)
    else:
        variance = lighting.variance[idx]
        variance[:, COLOUR_CHANNELS] = pool_variance(variance[:, COLOUR_CHANNELS], ~dark, samples.normal,
                                                     chart, xy, samples.atlas_size, basis=samples.basis)
    map_se = map_stderr(variance)
    carried = map_se ** 2
    job.timings["noise"] += time.perf_counter() - t0
    denoised = stochastic if job.oidn is None else job.oidn[idx]
    if job.smooth:
        t1 = time.perf_counter()
        if job.oidn is not None:
            denoised = clamp_to_noise(denoised, stochastic, variance)
        denoised, carried = _smooth_stochastic(denoised, carried, samples, chart, job.chart_size[idx],
                                               job.distinct, small_chart=2 if job.guided else SMALL_CHART)
        job.timings["smooth"] += time.perf_counter() - t1
    stochastic, variance, dark, denoised = stochastic[core], variance[core], dark[core], denoised[core]
    map_se, carried = map_se[core], carried[core]
    t1 = time.perf_counter()
    denoised = clamp_to_noise(denoised, stochastic, variance)
    job.timings["clamp"] += time.perf_counter() - t1
    delta = lighting.delta[idx[core]]
    k = len(denoised)
    before, after = np.empty((k, 8)), np.empty((k, 8))
    quiet, lit = np.empty((k, 8), bool), np.empty((k, 8), bool)
    # a texel that none of its samples' sampled light reached (under a box, inside a wall)
    # stays black: OIDN would lend it its neighbours' light (on the Cornell box, 162 of 168
    # such texels at 4096 samples). So does each colour channel none of its samples reached:
    # the pooled variance and the basis-free average would lend light to a lobe that faces
    # away from it (curved Mitsuba case at 64 samples: a b0 that Mitsuba and every round see
    # as 0 came out at 3% of the mean)
    _finish(denoised, stochastic, delta, map_se, np.ascontiguousarray(carried), dark, job.noise_target,
            COLOUR_CHANNELS, DOM_MAP, DIR_START, before, after, quiet, lit)
    return combine(delta, denoised), before, after, quiet, lit
