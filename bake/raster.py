"""UV-space rasterization: one sample per covered atlas texel, and the anti-leak step.

A texel is covered by a triangle when its centre lies inside the triangle's lightmap UVs
(edges inclusive). Candidates are each triangle's bounding box of texel centres, flattened
into one index range and tested in chunks, so work and memory follow the atlas size and no
Python loop runs per texel. A texel centre on a shared edge (or under overlapping
triangles) goes to the triangle it lies deepest inside, ties to the lowest face id.
Conservative extra: a triangle of non-zero area that contains no texel centre at all (thin
or tiny) claims every free texel its UV triangle overlaps, sampled at its point nearest the
texel centre, so thin strips and tiny charts still get samples.

Anti-leak: a sample whose texel centre lies inside closed geometry (a floor texel under a
wall) sees the back of a surface within a texel of it. Four short rays in the tangent plane
(+-t, +-b, one texel long) find the nearest back face; the sample moves just in front of it.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from jaxlm.baker.frames import rnm_basis, tangent_frames, texture_tangents
from jaxlm.baker.normals import face_normals
from jaxlm.baker.trace import Tracer
from jaxlm.baker.types import Samples, Scene
from jaxlm.baker.unwrap import Unwrap
from jaxlm.contracts.arrays import unit_and_length

CHUNK = 1 << 20          # candidate texels per chunk
EDGE_TOL = 1e-9          # barycentric slack: centres on an edge count as inside
# Samples sit at least this barycentric weight inside their face: a sample exactly on an edge
# shared with a perpendicular wall would start its rays on that wall and hit it at t = 0.
BARY_INSET = 1e-4
LEAK_CHUNK = 1 << 16     # samples per anti-leak work item
SAMPLE_CHUNK = 1 << 18   # samples per geometry work item


@dataclass(frozen=True)
class Coverage:
    """Which triangle owns each covered texel, sorted by pixel index y*W + x.

    face: (N,) int64; texel_xy: (N, 2) int32; bary: (N, 3) float64 barycentrics of the
    texel centre (or the centroid for conservative samples) in that face.
    """

    face: np.ndarray
    texel_xy: np.ndarray
    bary: np.ndarray


def barycentric(tri: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Barycentrics of 2-D points. tri (n, 3, 2), p (n, 2) float64 -> ((n, 3), twice-area (n,)).

    Degenerate triangles (zero UV area) give -inf barycentrics, so they own no centre."""
    a = tri[:, 0]
    v0, v1, v2 = tri[:, 1] - a, tri[:, 2] - a, p - a
    det = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    ok = det != 0
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    beta = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) * inv
    gamma = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) * inv
    bary = np.stack([1.0 - beta - gamma, beta, gamma], axis=1)
    bary[~ok] = -np.inf
    return bary, det


def _barycentric_planes(uv_pixels: np.ndarray) -> np.ndarray:
    """(F, 3, 3) float64: barycentric k of pixel point (x, y) in face f is
    c[f, k, 0] * x + c[f, k, 1] * y + c[f, k, 2] (an affine function). Faces of zero UV area
    get the constant -1: they contain no point."""
    a, b, c = uv_pixels[:, 0], uv_pixels[:, 1], uv_pixels[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    ok = det != 0
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    beta = np.stack([(c[:, 1] - a[:, 1]), -(c[:, 0] - a[:, 0]),
                     a[:, 1] * (c[:, 0] - a[:, 0]) - a[:, 0] * (c[:, 1] - a[:, 1])], axis=1) * inv[:, None]
    gamma = np.stack([-(b[:, 1] - a[:, 1]), (b[:, 0] - a[:, 0]),
                      a[:, 0] * (b[:, 1] - a[:, 1]) - a[:, 1] * (b[:, 0] - a[:, 0])], axis=1) * inv[:, None]
    alpha = -beta - gamma
    alpha[:, 2] += 1.0
    planes = np.stack([alpha, beta, gamma], axis=1)
    planes[~ok] = (0.0, 0.0, -1.0)
    return planes


def _covered(uv_pixels: np.ndarray, planes: np.ndarray, faces: np.ndarray,
             atlas_size: tuple[int, int], conservative: bool):
    """The texels a subset of faces covers: (pixel index y*W+x, face, depth) arrays.

    Centre rule: the texel centre lies inside (all barycentrics >= -EDGE_TOL). Conservative
    rule: the triangle overlaps the texel square (2-D separating axes: bounding boxes and the
    three edge lines; barycentric k peaks over the square at its centre value plus
    (|dk/dx| + |dk/dy|) / 2). depth = min barycentric at the centre (< 0 when outside).
    Chunks of about CHUNK candidates run on a thread pool (numpy releases the GIL).
    """
    width, height = atlas_size
    tri = uv_pixels[faces]
    if conservative:      # texel squares [x, x+1] that overlap [min, max] with non-zero width
        lo = np.floor(tri.min(axis=1))
        hi = np.maximum(np.ceil(tri.max(axis=1)) - 1, lo)
    else:                 # texel centres x + .5 inside [min, max]
        lo = np.floor(tri.min(axis=1) - 0.5) + 1
        hi = np.floor(tri.max(axis=1) - 0.5)
    lo = np.maximum(lo, 0).astype(np.int64)
    hi = np.minimum(hi, [width - 1, height - 1]).astype(np.int64)
    span = np.maximum(hi - lo + 1, 0)                        # (n, 2) box size in texels
    counts = span[:, 0] * span[:, 1]
    ends = np.cumsum(counts)
    starts = ends - counts
    total = int(ends[-1]) if len(ends) else 0
    cuts = np.searchsorted(ends, np.arange(CHUNK, total, CHUNK), side="left") + 1
    bounds = np.unique(np.concatenate([[0], np.minimum(cuts, len(counts)), [len(counts)]]))

    def chunk(i0: int, i1: int):
        i = np.repeat(np.arange(i0, i1), counts[i0:i1])
        local = np.arange(len(i), dtype=np.int64) - (starts[i] - starts[i0])
        x = lo[i, 0] + local % span[i, 0]
        y = lo[i, 1] + local // span[i, 0]
        c = planes[faces[i]]                                  # (n, 3, 3)
        bary = c[:, :, 0] * (x + 0.5)[:, None] + c[:, :, 1] * (y + 0.5)[:, None] + c[:, :, 2]
        depth = bary.min(axis=1)
        if conservative:
            reach = 0.5 * (np.abs(c[:, :, 0]) + np.abs(c[:, :, 1]))
            inside = (bary + reach > EDGE_TOL).all(axis=1)
        else:
            inside = depth >= -EDGE_TOL
        return y[inside] * width + x[inside], faces[i[inside]], depth[inside]

    with ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        parts = list(pool.map(chunk, bounds[:-1], bounds[1:]))
    return (np.concatenate([p[0] for p in parts] + [np.zeros(0, np.int64)]),
            np.concatenate([p[1] for p in parts] + [np.zeros(0, np.int64)]),
            np.concatenate([p[2] for p in parts] + [np.zeros(0)]))


def _best_per_pixel(pix: np.ndarray, face: np.ndarray, score: np.ndarray) -> np.ndarray:
    """Indices of one entry per distinct pixel, sorted by pixel: the highest score, ties to
    the lowest face. pix, face int64 (n,), score float64 (n,).

    One stable integer sort; the three-key sort runs only on the few pixels claimed twice
    (texel centres on shared edges), since lexsort over all of them costs ~10x more."""
    order = np.argsort(pix, kind="stable")
    sorted_pix = pix[order]
    same = sorted_pix[1:] == sorted_pix[:-1]
    shared = np.zeros(len(order), dtype=bool)
    shared[1:] |= same
    shared[:-1] |= same
    at = np.flatnonzero(shared)                              # positions in `order`
    d = order[at]
    rank = np.lexsort((face[d], -score[d], pix[d]))
    at, d = at[rank], d[rank]
    first = np.ones(len(d), dtype=bool)
    first[1:] = pix[d][1:] != pix[d][:-1]
    chosen = ~shared
    chosen[at[first]] = True
    return order[chosen]


def cover(uv_pixels: np.ndarray, atlas_size: tuple[int, int], world_area: np.ndarray) -> Coverage:
    """Rasterize triangles given in atlas pixel units.

    uv_pixels: (F, 3, 2) float64, u*W and v*H per corner. world_area: (F,) float64: faces of
    zero area are no surface and get no conservative samples. Every face first claims the
    texels whose centre it contains; a face that got none (thin or tiny) then claims every
    texel it overlaps that no centre hit took, at the point of the face nearest the centre
    (barycentrics clamped); a face of zero UV area (but not zero world area) the texel of its
    centroid. Returns the Coverage of the atlas.
    """
    width, height = atlas_size
    planes = _barycentric_planes(uv_pixels)
    all_faces = np.arange(len(uv_pixels))
    pix, face, score = _covered(uv_pixels, planes, all_faces, atlas_size, conservative=False)

    has_hit = np.zeros(len(uv_pixels), dtype=bool)
    has_hit[face] = True
    lonely = ~has_hit & (world_area > 0)
    e1, e2 = uv_pixels[:, 1] - uv_pixels[:, 0], uv_pixels[:, 2] - uv_pixels[:, 0]
    flat_uv = e1[:, 0] * e2[:, 1] - e2[:, 0] * e1[:, 1] == 0
    thin = np.flatnonzero(lonely & ~flat_uv)
    extra_pix, extra_face, extra_score = _covered(uv_pixels, planes, thin, atlas_size, conservative=True)
    flat = np.flatnonzero(lonely & flat_uv)
    centroid = uv_pixels[flat].mean(axis=1)
    cx = np.clip(np.floor(centroid[:, 0]), 0, width - 1).astype(np.int64)
    cy = np.clip(np.floor(centroid[:, 1]), 0, height - 1).astype(np.int64)
    # Centre hits have depth >= -EDGE_TOL; conservative ones less; centroid ones least: each
    # later kind only fills texels the earlier ones left free.
    pix = np.concatenate([pix, extra_pix, cy * width + cx])
    face = np.concatenate([face, extra_face, flat])
    score = np.concatenate([score, extra_score, np.full(len(flat), -np.inf)])

    keep = _best_per_pixel(pix, face, score)
    pix, face, centroid_mask = pix[keep], face[keep], np.isneginf(score[keep])
    texel_xy = np.stack([pix % width, pix // width], axis=1).astype(np.int32)

    bary, _ = barycentric(uv_pixels[face], texel_xy + 0.5)
    bary[centroid_mask] = 1.0 / 3.0
    # Clamp into the triangle (edge-exact centres may come out a hair negative; conservative
    # texels' centres lie outside) and renormalise: a point on the face, off its edges.
    bary = np.clip(bary, BARY_INSET, None)
    bary /= bary.sum(axis=1, keepdims=True)
    return Coverage(face=face, texel_xy=texel_xy, bary=bary)


def texel_world_size(world_area: np.ndarray, uv_pixels: np.ndarray) -> np.ndarray:
    """(F,) float64 world length of one texel side on each face: sqrt(area / texel area).

    world_area (F,), uv_pixels (F, 3, 2) float64. Faces of zero UV area get sqrt(area)."""
    e1, e2 = uv_pixels[:, 1] - uv_pixels[:, 0], uv_pixels[:, 2] - uv_pixels[:, 0]
    uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e2[:, 0] * e1[:, 1])
    return np.sqrt(np.divide(world_area, uv_area, out=world_area.copy(), where=uv_area > 0))


def push_out_of_geometry(tracer: Tracer, position: np.ndarray, normal: np.ndarray,
                         tangent: np.ndarray, bitangent: np.ndarray, reach: np.ndarray,
                         *, progress: bool = True) -> tuple[np.ndarray, int]:
    """The anti-leak step.

    position, normal, tangent, bitangent: (N, 3) float64; reach: (N,) float64 ray length.
    Rays leave from the position lifted off its surface by tracer.eps along the normal, in
    directions +-t, +-b. Where the nearest hit is a back face (the ray leaves a solid), the
    sample moves to that hit point plus eps along the hit face's normal. Returns the new
    positions (N, 3) float64 and how many samples moved. Rays count as effect "antileak".
    """
    moved_total = 0
    out = position.copy()

    def work(a: int) -> int:
        b = min(a + LEAK_CHUNK, len(position))
        p, n = position[a:b], normal[a:b]
        origin = p + tracer.eps(p)[:, None] * n
        best_t = np.full(b - a, np.inf)
        best_p = np.zeros((b - a, 3))
        for d in (tangent[a:b], -tangent[a:b], bitangent[a:b], -bitangent[a:b]):
            hits = tracer.intersect(origin.astype(np.float32), d.astype(np.float32),
                                    reach[a:b], "antileak")
            hit = hits.face >= 0
            hit_normal = tracer.face_normal[np.where(hit, hits.face, 0)]
            back = hit & (np.einsum("nx,nx->n", hit_normal, d) > 0) & (hits.t < best_t)
            if back.any():
                t = hits.t[back].astype(np.float64)[:, None]
                target = origin[back] + d[back] * t
                best_p[back] = target + tracer.eps(target)[:, None] * hit_normal[back]
                best_t[back] = hits.t[back]
        moved = np.isfinite(best_t)
        out[a:b][moved] = best_p[moved]
        return int(moved.sum())

    starts = range(0, len(position), LEAK_CHUNK)
    for moved in tracer.map(work, starts, total=len(starts), desc="anti-leak", progress=progress):
        moved_total += moved
    return out, moved_total


@dataclass(frozen=True)
class SampleGeometry:
    """The samples' geometry before anti-leak: what `sample_geometry` computes."""

    coverage: Coverage
    position: np.ndarray     # (N, 3) float64, on the surface
    normal: np.ndarray       # (N, 3) float64 unit
    tangent: np.ndarray      # (N, 3) float64 unit
    bitangent: np.ndarray    # (N, 3) float64 unit
    basis: np.ndarray        # (N, 3, 3) float64
    texel_size: np.ndarray   # (N,) float64 world size of the sample's texel


def sample_geometry(vertices: np.ndarray, faces: np.ndarray, corner_normals: np.ndarray | None,
                    tex_uv: np.ndarray | None, uv: np.ndarray, uv_faces: np.ndarray,
                    atlas_size: tuple[int, int]) -> SampleGeometry:
    """Rasterize the scene into its atlas and build each sample's geometry.

    vertices (V, 3), faces (F, 3): the scene soup (float64 / int). corner_normals
    (F, 3, 3) or None (flat). tex_uv (V, 2) or None: texture UVs for the tangent frames.
    uv (V', 2) in [0, 1] and uv_faces (F, 3): the lightmap unwrap, same face order.
    """
    tri = vertices[faces]                                     # (F, 3, 3)
    face_normal, world_area = face_normals(vertices, faces)
    uv_pixels = uv[uv_faces] * np.asarray(atlas_size, dtype=np.float64)
    cov = cover(uv_pixels, atlas_size, world_area)
    hint, sign = texture_tangents(vertices, faces, tex_uv)
    size = texel_world_size(world_area, uv_pixels)
    n = len(cov.face)
    out = {k: np.empty((n, 3)) for k in ("position", "normal", "tangent", "bitangent")}
    basis = np.empty((n, 3, 3))

    def fill(a: int) -> None:
        b = min(a + SAMPLE_CHUNK, n)
        f, w = cov.face[a:b], cov.bary[a:b]
        out["position"][a:b] = np.einsum("nc,ncx->nx", w, tri[f])
        if corner_normals is None:
            normal = face_normal[f]
        else:   # corner normals that cancel out fall back to the face normal
            normal, length = unit_and_length(np.einsum("nc,ncx->nx", w, corner_normals[f]))
            normal = np.where((length > 0)[:, None], normal, face_normal[f])
        normal[np.linalg.norm(normal, axis=1) == 0] = (0.0, 0.0, 1.0)
        tangent, bitangent = tangent_frames(normal, hint[f], sign[f])
        out["normal"][a:b], out["tangent"][a:b], out["bitangent"][a:b] = normal, tangent, bitangent
        basis[a:b] = rnm_basis(normal, tangent, bitangent)

    with ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        list(pool.map(fill, range(0, n, SAMPLE_CHUNK)))
    return SampleGeometry(coverage=cov, basis=basis, texel_size=size[cov.face], **out)


def rasterize(scene: Scene, unwrapped: Unwrap, tracer: Tracer, *, progress: bool = True) -> Samples:
    """All samples of the scene's atlas: rasterize, frames, RNM basis, then anti-leak.

    Samples.extra holds "chart" (N,) int32 chart ids (for the denoiser) and
    "antileak_moved" (int), the number of samples moved out of geometry.
    """
    geo = sample_geometry(scene.vertices, scene.faces, scene.corner_normals, scene.tex_uv,
                          unwrapped.uv, unwrapped.faces, unwrapped.atlas_size)
    position, moved = push_out_of_geometry(tracer, geo.position, geo.normal, geo.tangent,
                                           geo.bitangent, geo.texel_size, progress=progress)
    face = geo.coverage.face
    return Samples(position=position, normal=geo.normal, face=face, basis=geo.basis,
                   texel_xy=geo.coverage.texel_xy, atlas_size=unwrapped.atlas_size,
                   extra={"chart": unwrapped.chart[face], "antileak_moved": moved})
