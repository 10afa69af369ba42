"""Lightmap UVs: xatlas charts packed into one atlas, charts aligned to 4x4 blocks.

With `resolution` R the atlas is exactly R x R: xatlas packs at a texel density (texels per
world unit) close to the largest for which everything fits one R x R atlas, found by a few
trial packs
(xatlas's own estimate of the density overflows into several atlases, or into a far larger
one, on real levels). With `texels_per_unit` the density is given and the atlas is as large as xatlas
makes it (rounded up to a multiple of 4).

Charts are padded by one texel and start on 4x4 block boundaries, so no BC block holds texels
of two charts and bilinear filtering never reads another chart. A level with more charts than
the atlas has 4x4 blocks (the 31k-chart monastery below 1024^2) falls back to unaligned charts
without padding, the only way it fits; `Unwrap.layout` says which was used.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import xatlas

from jaxlm.contracts.errors import JaxlmError

TARGET_USE = 0.88    # used fraction of the atlas the density search aims at first
USE_TOL = 0.05       # a fitting pack this close to the target is accepted
MAX_TRIES = 6
MAX_SIDE = 16384         # the largest atlas (as bake.resolution)
ASSUMED_USE = 0.5        # used fraction of an atlas xatlas packs at a given density (estimate)
BYTES_PER_TEXEL = 320    # peak bake memory per texel (13.3 M texels peaked at 4.1 GB)
BISECT_TRIES = 12    # further packs where the model's steps stop short of the target
POOR_DENSITY = 0.5   # of the 35%-fill density: below it the unaligned layout is tried as well


@dataclass(frozen=True)
class Unwrap:
    """The lightmap parameterisation of a triangle soup.

    vmapping: (V', ) int64, the input vertex of each atlas vertex (xatlas splits at seams).
    faces: (F, 3) int64 atlas-vertex indices, same face order as the input.
    uv: (V', 2) float64 in [0, 1]: pixel coordinates / atlas_size (texel centre of pixel
        (x, y) is ((x + .5) / W, (y + .5) / H)).
    chart: (F,) int32 chart id of each face.
    atlas_size: (W, H).
    texels_per_unit: texel density xatlas packed at.
    layout: the padding and block alignment used.
    """

    vmapping: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    chart: np.ndarray
    atlas_size: tuple[int, int]
    texels_per_unit: float
    layout: "Layout"


@dataclass(frozen=True)
class Layout:
    """How charts are packed: padding texels between charts, 4x4 block alignment."""

    padding: int
    block_align: bool


XATLAS_SETTLE_S = 0.01   # after each xatlas run (`_pack`)
# Preferred first; the fallback only when a level has more charts than the atlas has blocks.
LAYOUTS = (Layout(padding=1, block_align=True), Layout(padding=0, block_align=False))


def _pack(vertices: np.ndarray, faces: np.ndarray, texels_per_unit: float, resolution: int,
          layout: Layout):
    """One xatlas run at a given density; resolution 0 = one atlas as large as needed,
    else atlases of exactly resolution x resolution (as many as it takes). Returns the Atlas."""
    atlas = xatlas.Atlas()
    atlas.add_mesh(np.ascontiguousarray(vertices, dtype=np.float32),
                   np.ascontiguousarray(faces, dtype=np.uint32))
    pack = xatlas.PackOptions()
    pack.resolution = int(resolution)
    pack.texels_per_unit = float(texels_per_unit)
    pack.padding = layout.padding
    pack.blockAlign = layout.block_align
    pack.bilinear = True
    # Charts larger than the atlas are scaled down rather than failing to pack.
    pack.max_chart_size = max(4, int(resolution) - 4 * layout.padding - 4) if resolution else 0
    atlas.generate(xatlas.ChartOptions(), pack)
    # xatlas's destructor (when Python drops the Atlas) wakes its worker threads without their
    # mutex, so a worker still on its way back to sleep misses the wake-up and the join hangs
    # for ever (seen once, in CI under load). A pause lets the workers park first.
    time.sleep(XATLAS_SETTLE_S)
    return atlas


def _used(atlas) -> float:
    """Fraction of one atlas's area the charts use, summed over all atlases xatlas made."""
    return float(sum(atlas.get_utilization(i) for i in range(atlas.atlas_count)))


def _fit_resolution(vertices, faces, resolution: int, area: float):
    """Pack into one R x R atlas at a density close to the largest that fits.

    Block-aligned charts are preferred. Where they pack at less than POOR_DENSITY of the
    density that would fill 35% of the atlas (each chart then costs whole padded blocks, as
    in small atlases of few charts), the unaligned layout is searched too and the denser of
    the two wins: more texels per unit is more samples. Returns (atlas, texels_per_unit,
    layout).
    """
    guess = math.sqrt(0.35 * resolution ** 2 / area)
    found = []
    for layout in LAYOUTS:
        fit = _search_density(vertices, faces, resolution, layout, guess)
        if fit is not None:
            found.append((*fit, layout))
            if fit[1] >= POOR_DENSITY * guess:
                break
    if not found:
        raise JaxlmError(f"the scene has too many charts for a {resolution}x{resolution} atlas "
                         f"(each chart needs at least one texel); use a larger resolution")
    return max(found, key=lambda f: f[1])


def _search_density(vertices, faces, resolution: int, layout: "Layout", guess: float):
    """(atlas, texels_per_unit) of the densest one-atlas pack found with `layout`, or None
    when the layout cannot fit the charts at all.

    The used fraction of the atlas grows like c + k t^2 with the density t: c is the charts'
    minimum footprint (one texel or block each, plus padding), measured by a pack at a
    vanishing density (which also tells whether the layout can fit at all); k comes from the
    last pack. Each try aims at a used fraction `target`, lowered after an overflow. Where
    those steps stop short of the target (small atlases, few charts), the search bisects in
    log density between the best fit and the lowest overflow.
    """
    floor_t = guess * 1e-4
    floor = _pack(vertices, faces, floor_t, resolution, layout)
    if floor.atlas_count != 1:
        return None
    c = _used(floor)
    best = (floor_t, floor)
    over = math.inf                          # the lowest density that overflowed
    t, target = guess, TARGET_USE
    for _ in range(MAX_TRIES):
        atlas = _pack(vertices, faces, t, resolution, layout)
        used = _used(atlas)
        if atlas.atlas_count == 1:
            if t > best[0]:
                best = (t, atlas)
            if used >= target - USE_TOL:
                break
        else:
            over = min(over, t)
            target -= 0.04
        k = max(used - c, 1e-12) / t ** 2
        t = math.sqrt(max(target - c, 1e-12) / k)
        if atlas.atlas_count == 1 and t <= best[0]:
            break
        if t >= over:                        # the model overshoots a density that overflowed
            t = math.sqrt(best[0] * over)
    for _ in range(BISECT_TRIES):
        if _used(best[1]) >= target - USE_TOL or over <= best[0] * 1.02:
            break
        t = math.sqrt(best[0] * over) if over < math.inf else 2 * best[0]
        atlas = _pack(vertices, faces, t, resolution, layout)
        if atlas.atlas_count == 1:
            best = (t, atlas)
        else:
            over = t
    return best[1], best[0]


def _check_density(area: float, texels_per_unit: float) -> None:
    """JaxlmError, before xatlas runs, when a density would need an atlas side beyond
    MAX_SIDE (xatlas would try: memory grows for minutes). area: the surfaces' total area and
    texels_per_unit the density, both in the same (unit-extent) frame."""
    texels = area * texels_per_unit ** 2
    side = math.sqrt(texels / ASSUMED_USE)
    if side > MAX_SIDE:
        raise JaxlmError(f"texels_per_unit: this density gives about {texels:.3g} texels, an atlas of about "
                         f"{side:,.0f}x{side:,.0f} (about {texels * BYTES_PER_TEXEL / 2**30:,.0f} GiB to bake); "
                         f"the largest atlas is {MAX_SIDE}x{MAX_SIDE}: lower the density")


def _charts(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(F,) int32 chart id: connected components of faces over xatlas's split vertices."""
    f = len(faces)
    rows = np.repeat(np.arange(f), 3)
    graph = scipy.sparse.coo_matrix((np.ones(3 * f, dtype=np.int8), (rows, faces.reshape(-1) + f)),
                                    shape=(f + n_vertices, f + n_vertices))
    _, label = scipy.sparse.csgraph.connected_components(graph, directed=False)
    _, chart = np.unique(label[:f], return_inverse=True)
    return chart.astype(np.int32).reshape(-1)


def unwrap(vertices: np.ndarray, faces: np.ndarray, *, resolution: int | None = None,
           texels_per_unit: float | None = None) -> Unwrap:
    """xatlas unwrap of a world-space triangle soup. vertices (V, 3) float, faces (F, 3) int.

    Exactly one of `resolution` (atlas side, the atlas is R x R) and `texels_per_unit`.
    """
    if (resolution is None) == (texels_per_unit is None):
        raise JaxlmError("unwrap needs exactly one of resolution or texels_per_unit")
    faces = np.asarray(faces, dtype=np.int64)
    vertices = np.asarray(vertices, dtype=np.float64)
    # xatlas has fixed epsilons: unwrap a copy scaled to unit extent so that a scene gets the
    # same atlas at any scale (densities are converted to and from that unit frame).
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    unit = float((hi - lo).max()) or 1.0
    vertices = (vertices - lo) / unit
    if texels_per_unit is not None:
        texels_per_unit = texels_per_unit * unit
    tri = vertices[faces]
    area = float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())
    if area <= 0:
        raise JaxlmError("the scene's surfaces have zero total area")
    if resolution is not None:
        atlas, tpu, layout = _fit_resolution(vertices, faces, resolution, area)
        size = (resolution, resolution)
    else:
        _check_density(area, texels_per_unit)
        layout = LAYOUTS[0]
        atlas, tpu = _pack(vertices, faces, texels_per_unit, 0, layout), texels_per_unit
        size = (-(-atlas.width // 4) * 4, -(-atlas.height // 4) * 4)
    if atlas.atlas_count != 1:
        raise JaxlmError(f"xatlas produced {atlas.atlas_count} atlases, expected one")
    vmapping, new_faces, uv = atlas[0]
    new_faces = new_faces.astype(np.int64)
    vmapping = vmapping.astype(np.int64)
    if len(new_faces) != len(faces) or not np.array_equal(vmapping[new_faces], faces):
        raise JaxlmError("xatlas changed the face list")  # the bake relies on face order
    # xatlas normalises by its own atlas size; re-express in the requested atlas.
    pixels = uv.astype(np.float64) * (atlas.width, atlas.height)
    return Unwrap(vmapping=vmapping, faces=new_faces, uv=pixels / size,
                  chart=_charts(new_faces, len(vmapping)), atlas_size=size,
                  texels_per_unit=float(tpu) / unit, layout=layout)
