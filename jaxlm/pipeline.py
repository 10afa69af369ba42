"""`jaxlm optimize`: merge texels, assign them to BC blocks, encode; `Optimized.save` writes OUT/.

`optimize(baked)` runs in memory and returns a `jaxlm.contracts.optimized.Optimized`;
`optimize_file` is the command: load, optimize, save. Stages (each timed in report.json
"times_s"):
1. merge: jaxlm.merging.merge (skipped for layout "identity"; whole blocks for "blocks");
2. blocks: which pixel of the new atlas holds each merged texel (jaxlm.blocks);
3. encode: the ten textures with jaxlm.bc (BC6H UF16 for lighting; directions as jaxlm.bc
   chooses), decoded again with jaxlm.bc to measure the error;
4. write (Optimized.save): OUT/{hq,lq}_{dir,dom,b0,b1,b2}.dds, indirection.dds (every
   layout but identity), optimized.npz, report.json, atomically.

Layouts:
- "optimized": merged texels in blocks chosen by jaxlm.blocks.assign (surrogate-optimized);
- "sorted": merged texels in the merge's group order, 16 per block (not optimized);
- "identity": no merge; every texel at its baked pixel, in the baked atlas rounded up to
  multiples of 4; empty pixels take their nearest texel's value (nearest-neighbour
  dilation), so blocks on chart borders stay as uniform as their texels allow. This is the
  baseline users have today.
- "blocks": the identity atlas's 4x4 blocks, shared whole (`share_blocks`): the exact merge
  (BLOCK_MERGE_METHOD, whatever `method` says: there are 16x fewer rows than texels, and the
  fast merge's jitted rounds recompile for 480 channels) runs on blocks as rows of 16 x 30
  values (the rule on every texel pair at the same position), a uniform block (all 16
  texels within the rule of their mean) compared as its flat mean; then every baked texel is checked against its shared texel's mean and a block holding a
  violating texel is split off on its own (repeated until none). Only the positions a
  bilinear tap at the mesh's lightmap UVs can read count (jaxlm.blocks.shared.reachable_pixels):
  a block with none (gutter between charts) stores nothing and points at another block, and
  blocks whose readable positions are disjoint (chart edges) share one packed block
  (overlay_bins). The indirection holds one entry per block (jaxlm.blocks.shared), 2 bits
  per texel instead of 32.

The choice (layout "auto", the default; `choose`): identity, blocks and optimized at eps
CHOICE_EPS (or the eps given) are merged, as far as the rule needs, and their bytes predicted
exactly from the merge (`packed_bytes`); then, for the residency asked ("one" config resident by default, or
"both"), the fewest bytes within max_error, the least shaded error within a byte budget,
or by default the least shaded error x bytes within identity's bytes, the worst map within
BALANCE x the mean (or identity's own ratio). The atlas size follows from layout and eps: a reduced-resolution
bake is not something optimize can make (resampling the baked atlas would bleed across the
gutters of charts packed for full resolution). report.json "choice" records every candidate.

Never worse than identity (`fallback`, on by default for explicit layouts; the choice always
has identity among its candidates): a layout that takes no fewer bytes
than the identity layout with one config resident is checked against the identity layout's
mean lighting RMSLE. A layout loses when it is no better on either; then the blocks layout
is tried (unless it was the one asked for) and shipped if it does not lose, else identity.
report.json "fallback" records the comparisons either way.

Errors (report.json "textures"), per texture, over all N input texels and 3 channels, each
input texel compared with the decoded texture at its remap_xy:
- rmsle: sqrt(mean((log2(d + 1) - log2(x + 1))^2)); for direction maps on the stored values
  x * 0.5 + 0.5 (negative lighting counts as 0: UF16 cannot hold it);
- max_rel_err: max |d - x| / max(|x|, REL_FLOOR) (below REL_FLOOR errors count as absolute);
- max_abs_err: max |d - x|.
Bytes (report.json "bytes", `residency_bytes`): what a game keeps resident. raw_float32 =
N * 30 * 4 (the baked texels); bc = this layout's BC payload (ten maps); indirection = 4 bytes
per original atlas texel (R16G16_UINT; per 4x4 block for "blocks"), 0 for identity; total_both / total_one = payload of
ten maps (hq and lq resident) / of five (one config resident) plus the indirection;
identity_both / identity_one the same for the identity layout (one byte per texel of the
rounded baked atlas per map, no indirection); total_vs_identity_both / _one their ratios (the
headline); bc_vs_identity the payload-only ratio; dds_files = the written files with headers.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable

import numpy as np
from tqdm.auto import tqdm

import jaxlm.merging
from jaxlm import bc, blocks
from jaxlm.bc import texel_refine
from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS, LIGHTING, N_CHANNELS, TEXTURES, is_direction, texture_columns
from jaxlm.contracts.dds import INDIRECTION_TEXEL_BYTES
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.merged import Merged
from jaxlm.contracts.files import check_output
from jaxlm.contracts.optimized import BLOCKS, IDENTITY, KIND, Optimized, build_indirection
from jaxlm.contracts.stages import Stages
from jaxlm.blocks import shared
from jaxlm.blocks.layout import grid_shape
from jaxlm.merging import criterion, exact

AUTO = "auto"   # choose the layout and eps (`choose`)
LAYOUTS = (AUTO, "optimized", "sorted", "identity", BLOCKS)
RESIDENT = ("one", "both")   # configs a game keeps resident: one of hq/lq (what a player runs) or both
RESIDENT_WORDS = {"one": "one config resident", "both": "hq and lq resident"}
DEFAULT_RESIDENT = "one"
CHOICE_LAYOUTS = (BLOCKS, "optimized")   # what `choose` tries besides identity
CHOICE_EPS = (0.005, 0.01, 0.02, 0.04)   # the eps `choose` tries (the rate-distortion benchmark's)
SAMPLE_BLOCKS = 1 << 16   # more identity blocks (with texels) than this: `choose` estimates its errors
# With neither budget nor max error: the worst lighting map's RMSLE may be at most BALANCE x
# the mean (or identity's own ratio, if larger).
BALANCE = 1.5
BLOCK_MERGE_METHOD = "exact"   # what the blocks layout merges whole blocks with (`share_blocks`; report.json)
REL_FLOOR = 1e-3
BASIS_MAPS = ("b0", "b1", "b2")   # the maps the runtime blends (jaxlm.rendering sits above this layer)
BC_BLOCK_BYTES = 16   # one 4x4 block of BC6H or BC7
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])   # Rec. 709, as jaxlm.rendering.shading.luminance


def round_up4(size) -> tuple[int, int]:
    """(W, H) rounded up to multiples of 4 (at least 4)."""
    return tuple(max(4, -(-int(s) // 4) * 4) for s in size)


def check_options(eps: float, abs_tol: float, method: str, layout: str, seed: int) -> tuple[float, float]:
    """Validate the options (JaxlmError naming the bad one); returns (eps, abs_tol) as floats."""
    if layout not in LAYOUTS:
        raise JaxlmError(f"unknown layout {layout!r}; expected one of {', '.join(LAYOUTS)}")
    return jaxlm.merging.check_options(method, eps, abs_tol, seed)


def check_choice(layout: str, budget, resident: str, max_error) -> None:
    """Validate the choice's options (JaxlmError naming the bad one): budget a positive whole
    number of bytes, max_error a positive finite number, both only with layout auto."""
    if resident not in RESIDENT:
        raise JaxlmError(f"unknown residency {resident!r}; expected one of {', '.join(RESIDENT)}")
    if budget is not None and (isinstance(budget, bool) or not float(budget).is_integer() or budget <= 0):
        raise JaxlmError(f"budget must be a positive whole number of bytes, got {budget!r}")
    if max_error is not None and not (np.isfinite(max_error) and max_error > 0):
        raise JaxlmError(f"max error must be a positive finite number, got {max_error!r}")
    if layout != AUTO and (budget is not None or max_error is not None):
        raise JaxlmError(f"a budget or max error lets optimize choose the layout: use layout {AUTO!r}, "
                         f"not {layout!r}")


# --------------------------------------------------------------------------- layouts
def identity_layout(texel_xy: np.ndarray, atlas_size) -> tuple[np.ndarray, tuple[int, int]]:
    """Source texel of every pixel of the identity atlas: int64 (H', W') and (W', H').

    Empty pixels take the nearest texel (Euclidean, scipy's distance transform).
    """
    size = round_up4(atlas_size)
    return fill_index(texel_xy, size), size


def block_layout(order: np.ndarray, n_merged: int) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """Atlas of a block order: (source int64 (H', W') merged index per pixel, pixel int32
    (M, 2) of each merged texel, (W', H'))."""
    cells, grid = blocks.block_cells(len(order) // blocks.BLOCK)
    source = blocks.atlas_image(np.arange(n_merged, dtype=np.int64)[:, None], order, cells, grid)[..., 0]
    return source, blocks.remap_pixels(order, n_merged, cells), (4 * grid[0], 4 * grid[1])


# --------------------------------------------------------------------------- errors
def stored_values(values: np.ndarray, direction: bool) -> np.ndarray:
    """The non-negative values the errors compare in log space, float64: x*0.5+0.5 for
    directions, max(x, 0) for lighting."""
    values = np.asarray(values, np.float64)
    return values * 0.5 + 0.5 if direction else np.maximum(values, 0)


def texture_errors(decoded: np.ndarray, original: np.ndarray, direction: bool, chunk: int = 1 << 20) -> dict:
    """rmsle, max_rel_err, max_abs_err (see module doc) of decoded vs original (N, 3)."""
    sq, rel, ab = 0.0, 0.0, 0.0
    for s in range(0, len(original), chunk):
        d, x = decoded[s:s + chunk].astype(np.float64), original[s:s + chunk].astype(np.float64)
        diff = np.log2(stored_values(d, direction) + 1) - np.log2(stored_values(x, direction) + 1)
        sq += float((diff * diff).sum())
        err = np.abs(d - x)
        ab = max(ab, float(err.max(initial=0)))
        rel = max(rel, float((err / np.maximum(np.abs(x), REL_FLOOR)).max(initial=0)))
    count = max(original.size, 1)
    return {"rmsle": float(np.sqrt(sq / count)), "max_rel_err": rel, "max_abs_err": ab}


def summarize(textures: dict) -> dict:
    """Over the eight lighting maps of per-texture errors (numbers only: verify recomputes each):
    the mean RMSLE, the worst map's and its ratio to the mean (the balance: no map sacrificed for
    another; `worst_map` names it), and the largest relative error."""
    rmsle = [textures[t]["rmsle"] for t in LIGHTING]
    mean = float(np.mean(rmsle))
    return {"mean_rmsle_lighting": mean, "worst_rmsle_lighting": float(max(rmsle)),
            "worst_vs_mean_lighting": float(max(rmsle) / mean) if mean > 0 else 1.0,
            "max_rel_err_lighting": float(max(textures[t]["max_rel_err"] for t in LIGHTING))}


def worst_map(textures: dict) -> str:
    """The lighting map of largest RMSLE (report.json "worst_map_lighting")."""
    return max(LIGHTING, key=lambda t: textures[t]["rmsle"])


def balance_summary(report: dict) -> str:
    """One line of a report's per-map balance: mean and worst lighting-map RMSLE."""
    return (f"lighting RMSLE mean {report['mean_rmsle_lighting']:.5f}, worst {report['worst_map_lighting']} "
            f"{report['worst_rmsle_lighting']:.5f} ({report['worst_vs_mean_lighting']:.2f}x the mean)")


def basis_luminance(values: np.ndarray) -> np.ndarray:
    """One basis map's share of the RNM lighting's luminance without a normal map (b0, b1, b2
    weighted 1/3 each, as jaxlm.rendering.shading; negative lighting as 0): values float32
    (N, 3) -> float64 (N,). Summed over a config's three basis maps: its shaded luminance."""
    return stored_values(values, False) @ LUMINANCE / 3


def shaded_errors(baked: Baked, decoded_luminance: dict, chunk: int = 1 << 20,
                  rows: np.ndarray | None = None) -> dict:
    """Texel-space proxy of the render error (report.json "shaded_dlog2"), per config: the mean
    over the N texels of |Δ log2 luminance| between the RNM lighting the runtime shades from
    the decoded maps and from the baked texels; luminance floors at 1e-3 of the baked mean as
    jaxlm.studies.view_error.render_error does. decoded_luminance: config -> float64 (N,), the
    sum of `basis_luminance` of its decoded basis maps at each texel's remap_xy (the encode
    loop adds them up, so no map is decoded twice). rows: int (n,), the texels decoded_luminance
    holds (n,) and the mean is over (None: all N; the floor is the mean over all N either way).
    Returns {config: float, "max": the larger}."""
    texels, out = baked.texels, {}
    for config in CONFIGS:
        columns = [texture_columns(f"{config}_{m}") for m in BASIS_MAPS]
        lum_x = np.empty(len(texels))
        for s in range(0, len(texels), chunk):
            lum_x[s:s + chunk] = sum(basis_luminance(texels[s:s + chunk, c]) for c in columns)
        floor = 1e-3 * max(float(lum_x.mean()), 1e-12)
        lum_d, lum_x = decoded_luminance[config], lum_x if rows is None else lum_x[rows]
        out[config] = float(np.abs(np.log2(lum_d + floor) - np.log2(lum_x + floor)).mean())
    out["max"] = max(out[c] for c in CONFIGS)
    return out


# --------------------------------------------------------------------------- bytes
def residency_bytes(texture_bytes: dict[str, int], indirection: int, identity_texture: int) -> dict:
    """Resident bytes (module doc): texture_bytes TEXTURES name -> BC payload bytes,
    indirection: the indirection's bytes (0 for none), identity_texture: one identity-layout
    map's payload. Returns the report.json "bytes" entries besides raw_float32 and dds_files."""
    bc_total = sum(texture_bytes.values())
    one = max(sum(b for t, b in texture_bytes.items() if t.startswith(f"{c}_")) for c in CONFIGS)
    identity_both, identity_one = len(TEXTURES) * identity_texture, len(TEXTURES) // len(CONFIGS) * identity_texture
    return {"bc": bc_total, "indirection": indirection,
            "total_both": bc_total + indirection, "total_one": one + indirection,
            "identity_both": identity_both, "identity_one": identity_one,
            "total_vs_identity_both": (bc_total + indirection) / identity_both,
            "total_vs_identity_one": (one + indirection) / identity_one,
            "bc_vs_identity": bc_total / identity_both}


def bytes_summary(sizes: dict) -> str:
    """One line of a report.json "bytes" dict: totals for both residency cases against identity."""
    return (f"{sizes['total_both']} bytes with hq+lq resident ({sizes['total_vs_identity_both']:.1%} of identity), "
            f"{sizes['total_one']} with one config ({sizes['total_vs_identity_one']:.1%}); "
            f"BC payload {sizes['bc']} + indirection {sizes['indirection']}")


# --------------------------------------------------------------------------- the pipeline
def _merge(texels, *, layout, method, eps, abs_tol, seed, progress) -> Merged:
    """The merge stage; the identity layout merges nothing (one group per texel)."""
    if layout == "identity":
        return Merged(np.arange(len(texels), dtype=np.int32), texels, eps, abs_tol, {}, source="identity")
    return jaxlm.merging.merge(texels, method=method, eps=eps, abs_tol=abs_tol, seed=seed, progress=progress)


@dataclass
class Packing:
    """A layout's packed atlas: source int64 (H', W'), per pixel a row of values float32 (R, 30)
    (the merged texels, for the blocks layout followed by the values of slots no texel lands
    on); remap_xy int32 (N, 2); size (W', H'); indirection uint16 (per texel or per block,
    jaxlm.contracts.optimized) or None for identity; stats for report.json "blocks"."""

    source: np.ndarray
    values: np.ndarray
    remap_xy: np.ndarray
    size: tuple[int, int]
    indirection: np.ndarray | None
    stats: dict


def _blocks(merged: Merged, baked: Baked, layout, progress) -> Packing:
    """The blocks stage of the texel layouts ("optimized", "sorted", "identity")."""
    if layout == IDENTITY:
        source, size = identity_layout(baked.texel_xy, baked.atlas_size)
        return Packing(source, merged.merged, np.asarray(baked.texel_xy, np.int32), size, None, {})
    group, means = merged.group, merged.merged
    # A baked pixel per merged texel (its first member's) for the spatial start.
    first = np.empty(len(means), np.int64)
    first[group[::-1]] = np.arange(len(group) - 1, -1, -1)
    a = blocks.assign(means, method=layout, pixels=baked.texel_xy[first], progress=progress)
    source, pixel, size = block_layout(a.order, len(means))
    stats = dict(a.stats)
    stats["passes"] = [vars(p) for p in a.passes]
    remap_xy = pixel[group]
    return Packing(source, means, remap_xy, size, build_indirection(remap_xy, baked.texel_xy, baked.atlas_size),
                   stats)


# --------------------------------------------------------------------------- the blocks layout
@dataclass
class BlockSharing:
    """Where each original 4x4 block's content lives: packed int64 (B,) block -> packed block
    (jaxlm.blocks.shared numbering); rows int64 (B, 16) the texel (or, at an empty pixel, the
    nearest texel) at each position; reach bool (B, 16) the positions a tap can read; live
    bool (B,) blocks with any (the others point anywhere); block, position int64 (N,) of every
    texel; grid (bw, bh)."""

    packed: np.ndarray
    rows: np.ndarray
    reach: np.ndarray
    live: np.ndarray
    block: np.ndarray
    position: np.ndarray
    grid: tuple[int, int]
    stats: dict


def uniform_block_keys(values: np.ndarray, eps: float, abs_tol: float,
                       chunk: int = 1 << 15) -> tuple[np.ndarray, np.ndarray]:
    """The blocks merge's keys, made in place of values float32 (L, 16, 30): (keys float32
    (L, 480), a view of values, uniform bool (L,)), `shared.collapse_uniform` on `chunk`
    blocks at a time, so that its float64 temporaries are those of a chunk (of all 12 M
    texels at once, ~12 GB)."""
    uniform = np.empty(len(values), bool)
    for a in range(0, len(values), chunk):
        part = values[a:a + chunk]
        means = part.mean(axis=1, dtype=np.float64)
        uniform[a:a + chunk] = criterion.members_ok(part, means[:, None, :], eps, abs_tol).all(axis=1)
        part[:] = shared.collapse_uniform(part, means, uniform[a:a + chunk]).reshape(part.shape)
    return values.reshape(len(values), -1), uniform


def share_blocks(baked: Baked, *, eps: float, abs_tol: float, seed: int,
                 progress: bool) -> tuple[Merged, BlockSharing]:
    """The blocks layout's merge stage (module doc): the texels' Merged (group: the packed
    texel of each texel, merged: their float64 means as float32, valid under the rule) and the
    sharing itself."""
    texels = baked.texels
    size = round_up4(baked.atlas_size)
    grid = (size[0] // 4, size[1] // 4)
    rows = shared.atlas_blocks(fill_index(baked.texel_xy, size)[..., None])[..., 0]      # (B, 16)
    reachable = shared.reachable_pixels(baked.texel_xy, tapped_pixels(baked), baked.atlas_size, size)
    reach = shared.atlas_blocks(reachable[..., None])[..., 0]                              # (B, 16)
    live = reach.any(axis=1)
    keys, uniform = uniform_block_keys(texels[rows[live]], eps, abs_tol)                  # (L, 480)
    # The exact merge indexes the blocks by their mean texel (pool: 16x less index memory).
    live_unique = exact.exact_merge(keys, eps=eps, abs_tol=abs_tol, seed=seed, progress=progress, pool=blocks.BLOCK)
    del keys
    unique = np.full(len(rows), live_unique[0], np.int64)   # an unreachable block may point anywhere
    unique[live] = live_unique
    block, position = shared.texel_blocks(baked.texel_xy, grid[0])
    unique, split = _split_violating(texels, unique, block, position, eps, abs_tol)
    # Unique blocks whose reachable positions are disjoint share one packed block.
    masks = np.zeros(int(unique.max()) + 1, np.int64)
    np.bitwise_or.at(masks, unique[live], shared.position_masks(reach[live]))
    packed = shared.overlay_bins(masks)[unique]
    group = criterion.compact(shared.slot_ids(packed, block, position))
    stats = {"blocks": len(rows), "unreachable_blocks": int((~live).sum()), "uniform_blocks": int(uniform.sum()),
             "unique_blocks": len(masks), "split_blocks": split, "packed_blocks": int(packed.max()) + 1,
             "method": BLOCK_MERGE_METHOD}
    stats["block_reduction"] = 1 - stats["packed_blocks"] / stats["blocks"]
    merged = Merged(group, criterion.group_means(texels, group).astype(np.float32), eps, abs_tol, stats,
                    source="the blocks merge")
    return merged, BlockSharing(packed, rows, reach, live, block, position, grid, stats)


def uv_triangles(baked: Baked) -> np.ndarray | None:
    """The mesh's lightmap UV triangles in baked-atlas pixels, float64 (F, 3, 2); None without
    a mesh."""
    if baked.mesh_faces is None or baked.mesh_uv is None or len(baked.mesh_faces) == 0:
        return None
    return np.asarray(baked.mesh_uv, np.float64)[baked.mesh_faces] * np.asarray(baked.atlas_size, np.float64)


def tapped_pixels(baked: Baked) -> np.ndarray | None:
    """bool (H, W): the baked-atlas pixels a bilinear tap reads when the mesh is sampled at its
    lightmap UVs; None without a mesh. A UV p taps pixel q when |p − (q + 0.5)| < 1 in x and y,
    so q is read when a UV triangle overlaps the 2x2 square around its centre: the bake's own
    conservative raster rule (jaxlm.baker.raster, unit squares) on the triangles halved,
    once per parity of q."""
    from jaxlm.baker import raster

    triangles = uv_triangles(baked)
    if triangles is None:
        return None
    w, h = (int(s) for s in baked.atlas_size)
    tapped = np.zeros((h + 1, w + 1), bool)
    for ax in (0, 1):
        for ay in (0, 1):
            # q = 2k + a: the square [q − 0.5, q + 1.5] becomes the unit square of pixel k.
            halved = (triangles + [0.5 - ax, 0.5 - ay]) / 2
            size = (w // 2 + 1, h // 2 + 1)
            pixels, _, _ = raster._covered(halved, raster._barycentric_planes(halved), np.arange(len(halved)),
                                           size, True)
            ky, kx = np.divmod(pixels, size[0])
            tapped[2 * ky + ay, 2 * kx + ax] = True
    return tapped[:h, :w]


def _split_violating(texels: np.ndarray, unique: np.ndarray, block: np.ndarray, position: np.ndarray,
                     eps: float, abs_tol: float) -> tuple[np.ndarray, int]:
    """Make a block sharing valid texel by texel: (unique int64 (B,), blocks split off). A
    texel's group is its shared slot; a block holding a texel outside the rule of its slot's
    mean gets a unique block of its own, until none is left (a block alone is always valid:
    one texel per slot)."""
    unique = criterion.compact(unique).astype(np.int64)
    split = 0
    while True:
        group = criterion.compact(shared.slot_ids(unique, block, position))
        bad = np.unique(block[criterion.group_violations(texels, group, eps, abs_tol)])
        if not len(bad):
            return unique, split
        split += len(bad)
        unique = unique.copy()
        unique[bad] = unique.max() + 1 + np.arange(len(bad))
        unique = criterion.compact(unique).astype(np.int64)


def block_packing(merged: Merged, baked: Baked, sharing: BlockSharing) -> Packing:
    """The blocks layout's blocks stage: the packed blocks in the packed atlas (Z-order cells),
    a slot no texel lands on holding the mean of the dilated values its blocks can read
    there, and the per-block indirection."""
    cells, grid, indirection = shared.packed_layout(sharing.packed, sharing.grid)
    n_slots = blocks.BLOCK * len(cells)
    texel_slot = shared.slot_ids(sharing.packed, sharing.block, sharing.position)
    slot_rows = np.full(n_slots, -1, np.int64)
    slot_rows[texel_slot] = merged.group
    empty = np.flatnonzero(slot_rows < 0)
    values = merged.merged
    if len(empty):
        live = np.flatnonzero(sharing.live)
        pair_slot = shared.slot_ids(sharing.packed, live[:, None], np.arange(blocks.BLOCK)[None, :])   # (L, 16)
        reach = sharing.reach[live]
        read = np.bincount(pair_slot[reach], minlength=n_slots) > 0
        use = reach | ~read[pair_slot]          # where no block reads a slot, any value does
        dilated = criterion.group_means(baked.texels[sharing.rows[live][use]], pair_slot[use], n_slots)
        slot_rows[empty] = len(values) + np.arange(len(empty))
        values = np.concatenate([values, dilated[empty].astype(np.float32)])
    source = shared.packed_source(slot_rows, cells, grid)
    return Packing(source, values, shared.slot_pixels_of(texel_slot, cells), (4 * grid[0], 4 * grid[1]),
                   indirection, dict(sharing.stats))


def optimize(baked: Baked, *, eps: float | None = None, abs_tol: float = criterion.DEFAULT_ABS_TOL,
             method: str = "fast", layout: str = AUTO, seed: int = 0, progress: bool = True,
             log: Callable[[str], None] | None = None, on_stage: Callable[[str, float], None] | None = None,
             fallback: bool = True, budget: int | None = None, resident: str = DEFAULT_RESIDENT,
             max_error: float | None = None) -> Optimized:
    """Merge, pack and encode a Baked lightmap in memory; `Optimized.save(dir)` writes OUT/.

    layout "auto" (the default) chooses the layout and eps itself (`choose`, report.json
    "choice"): budget (total bytes, indirection included, with `resident` "one" or "both"
    configs resident) and max_error (the shaded-error proxy of the render error, `shaded_errors`)
    bound it; eps, when given, is the only eps it tries. Another layout is that layout at eps
    (default criterion.DEFAULT_EPS), with the fallback below.
    progress: tqdm bars (and, without `log`, the stage lines through tqdm.write); log: where
    the stage lines go; on_stage(name, seconds) as each stage ends. fallback (layouts other
    than auto): never return something worse than the identity layout — where `layout` takes
    no fewer bytes than identity with one config resident and has no lower mean lighting
    RMSLE, say so and return the blocks layout if it does not lose that way too, else the
    identity layout (report.json "fallback" records the comparisons). Raises JaxlmError on bad
    input or options, and where no candidate meets budget and max_error.
    """
    check_choice(layout, budget, resident, max_error)
    if layout == AUTO:
        eps_grid = CHOICE_EPS if eps is None else (eps,)
        check_options(eps_grid[0], abs_tol, method, BLOCKS, seed)
    else:
        eps = criterion.DEFAULT_EPS if eps is None else eps
        eps, abs_tol = check_options(eps, abs_tol, method, layout, seed)
    baked.validate()
    if len(baked.texels) == 0:
        raise JaxlmError(f"{baked.source}: no texels")
    log = log or (tqdm.write if progress else None)
    if layout == AUTO:
        return choose(baked, eps_grid=eps_grid, budget=budget, resident=resident, max_error=max_error,
                      log=log, on_stage=on_stage, abs_tol=abs_tol, method=method, seed=seed, progress=progress)
    options = dict(eps=eps, abs_tol=abs_tol, method=method, seed=seed, progress=progress)
    chosen = _optimize(baked, Stages("jaxlm optimize", log=log, on_stage=on_stage), layout=layout, **options)
    if not fallback or layout == IDENTITY or _fewer_bytes(chosen.report):
        return chosen
    stages = Stages("jaxlm optimize (identity check)", log=log, on_stage=on_stage)
    identity = _optimize(baked, stages, layout=IDENTITY, **options)
    record = {"layout": layout, "identity_one": identity.report["bytes"]["identity_one"],
              "identity_mean_rmsle_lighting": identity.report["mean_rmsle_lighting"],
              **_standing(chosen.report), "candidates": {}}
    candidates = [chosen] + ([] if layout == BLOCKS else
                             [lambda: _optimize(baked, Stages("jaxlm optimize (blocks check)", log=log,
                                                              on_stage=on_stage), layout=BLOCKS, **options)])
    for candidate in candidates:
        candidate = candidate() if callable(candidate) else candidate
        name = candidate.report["layout"]
        record["candidates"][name] = _standing(candidate.report)
        if not _loses(candidate.report, identity.report):
            record["shipped"] = name
            if name != layout:
                stages.say(f"writing the {name} layout instead: it does not lose to identity "
                           f"({_standing_line(candidate.report, identity.report)})")
            candidate.report["fallback"] = record
            return candidate
        stages.say(f"layout {name} loses to identity on both bytes with one config resident and mean lighting "
                   f"RMSLE ({_standing_line(candidate.report, identity.report)})")
    stages.say("writing the identity layout instead")
    record["shipped"] = IDENTITY
    identity.report["fallback"] = record
    return identity


def _standing(report: dict) -> dict:
    """What the fallback compares of a layout's report: one-config bytes and mean lighting RMSLE."""
    return {"total_one": report["bytes"]["total_one"], "mean_rmsle_lighting": report["mean_rmsle_lighting"]}


def _standing_line(report: dict, identity: dict) -> str:
    """`_standing` of a report against identity's, as text."""
    return (f"{report['bytes']['total_one']} vs {identity['bytes']['total_one']} bytes, RMSLE "
            f"{report['mean_rmsle_lighting']:.5f} vs {identity['mean_rmsle_lighting']:.5f}")


def _fewer_bytes(report: dict) -> bool:
    """Whether a layout takes fewer bytes than the identity layout with one config resident."""
    return report["bytes"]["total_one"] < report["bytes"]["identity_one"]


def _loses(report: dict, identity: dict) -> bool:
    """Whether the identity layout is at least as good as a layout on both one-config bytes and
    mean lighting RMSLE (a tie on both goes to identity: it needs no indirection)."""
    return not _fewer_bytes(report) and report["mean_rmsle_lighting"] >= identity["mean_rmsle_lighting"]


# --------------------------------------------------------------------------- the choice
@dataclass
class Candidate:
    """One layout at one eps for `choose`: the bytes it will take (`packed_bytes`; None where
    it was not merged), its merge while it waits to be encoded ((Merged, BlockSharing or None,
    seconds), `_optimize`'s `merge`) and, once encoded, its Optimized; identity's estimate
    (`identity_estimate`) where its atlas has more than SAMPLE_BLOCKS blocks."""

    layout: str
    eps: float
    bytes: dict | None = None
    merge: tuple | None = None
    optimized: Optimized | None = None
    estimate: dict | None = None

    @property
    def report(self) -> dict | None:
        """What the rule reads of it: its Optimized's report, else its estimate, else None."""
        return self.estimate if self.optimized is None else self.optimized.report

    @property
    def name(self) -> str:
        return self.layout if self.layout == IDENTITY else f"{self.layout} eps {100 * self.eps:g}%"


def packed_bytes(baked: Baked, layout: str, merged: Merged, sharing: BlockSharing | None) -> dict:
    """`residency_bytes` of a layout known from its merge alone, before the blocks stage and
    encoding: every map is 16 bytes per 4x4 block of the packed atlas (BC6H and BC7), whose
    block grid follows from the packed block count (blocks.layout.grid_shape, as block_layout
    and shared.packed_layout place them); the indirection is 4 bytes per baked-atlas texel,
    per 4x4 block for the blocks layout."""
    id_w, id_h = round_up4(baked.atlas_size)
    if layout == IDENTITY:
        grid, indirection = (id_w // 4, id_h // 4), 0
    elif layout == BLOCKS:
        grid = grid_shape(int(sharing.packed.max()) + 1)
        indirection = sharing.grid[0] * sharing.grid[1] * INDIRECTION_TEXEL_BYTES
    else:
        grid = grid_shape(-(-len(merged.merged) // blocks.BLOCK))
        indirection = int(np.prod(baked.atlas_size)) * INDIRECTION_TEXEL_BYTES
    per_map = grid[0] * grid[1] * BC_BLOCK_BYTES
    return residency_bytes({t: per_map for t in TEXTURES}, indirection, id_w * id_h)


def choose(baked: Baked, *, eps_grid, budget: int | None, resident: str, max_error: float | None,
           log, on_stage, **options) -> Optimized:
    """Layout "auto" of `optimize`: identity and CHOICE_LAYOUTS at the eps of eps_grid are
    merged, their bytes with `resident` configs resident known from that (`packed_bytes`) —
    every eps for max_error, else per layout as far as it takes to find its finest eps that
    fits (`_finest_fitting`: the only one the rule can take) — and the candidates within the
    byte limit are encoded as the rule needs, from the merge already made:
    - max_error: the fewest bytes whose shaded error is within it, trying the fitting
      candidates in order of bytes (finer eps first on ties) until one does;
    - a budget alone: the least shaded error within it, per layout its finest fitting eps;
    - neither (the default): the least shaded error x bytes within identity's bytes, per
      layout its finest fitting eps, the worst map within BALANCE x the mean (or identity's).
    The byte limit is the budget, else identity's bytes (by default: never more than identity)
    or none (max_error alone). Identity's errors are estimated on SAMPLE_BLOCKS of its blocks
    where it has more (`identity_estimate`): it is encoded in full only if chosen. One line per
    candidate; report.json "choice". JaxlmError where nothing fits or meets the bound."""
    key = f"total_{resident}"

    def measure(c: Candidate, keep: bool) -> Candidate:
        stages = Stages(f"jaxlm optimize ({c.name})", log=log, on_stage=on_stage)
        merge = _merge_stage(baked, stages, layout=c.layout, eps=c.eps, **options)
        c.bytes = packed_bytes(baked, c.layout, *merge)
        # Only a merge that will be encoded is kept: nine merges of 12 M texels would not fit in
        # memory together; max_error's candidates merge again (the same seed gives the same merge).
        c.merge = (*merge, stages.seconds["merge"]) if keep and c.bytes[key] <= limit else None
        if c.layout != IDENTITY:   # a merge of 12 M texels takes minutes: say each as it ends
            fit = "" if np.isinf(limit) else ", within the byte limit" if c.bytes[key] <= limit else ", over the byte limit"
            stages.say(f"merged in {stages.seconds['merge']:.1f} s: {c.bytes[key]:,} bytes with "
                       f"{RESIDENT_WORDS[resident]}{fit}")
        return c

    def encoded(c: Candidate) -> Optimized:
        if c.optimized is None:
            stages = Stages(f"jaxlm optimize ({c.name})", log=log, on_stage=on_stage)
            c.optimized = _optimize(baked, stages, layout=c.layout, eps=c.eps, merge=c.merge, **options)
            c.merge = None
        return c.optimized

    def assessed(c: Candidate) -> dict:
        return c.report if c.report is not None else encoded(c).report

    limit = np.inf
    candidates = [measure(Candidate(IDENTITY, eps_grid[0]), keep=True)]
    if len(np.unique(shared.texel_blocks(baked.texel_xy, round_up4(baked.atlas_size)[0] // 4)[0])) > SAMPLE_BLOCKS:
        # Encoding a 12 M-texel identity atlas takes minutes, and the rule needs its errors alone
        # unless it is chosen: estimated from a sample of its blocks (encoded in full if chosen).
        stages = Stages("jaxlm optimize (identity, estimated)", log=log, on_stage=on_stage)
        estimate = candidates[0].estimate = stages.run("estimate", identity_estimate, baked, stages, SAMPLE_BLOCKS,
                                                       options["seed"])
        stages.say(f"estimated on {estimate['estimated']['blocks']:,} of {estimate['estimated']['of_blocks']:,} "
                   f"blocks in {stages.seconds['estimate']:.1f} s: {balance_summary(estimate)}; "
                   f"shaded error {estimate['shaded_dlog2']['max']:.5f}")
    identity = assessed(candidates[0])
    default = budget is None and max_error is None
    limit = budget if budget is not None else identity["bytes"][key] if max_error is None else np.inf
    for layout in CHOICE_LAYOUTS:
        layout_candidates = [Candidate(layout, eps) for eps in sorted(eps_grid)]
        candidates += layout_candidates
        if max_error is None:
            _finest_fitting(layout_candidates, measure, key, limit)
        else:
            for c in layout_candidates:
                measure(c, keep=False)
    measured = [c for c in candidates if c.bytes is not None]
    fits = [c for c in measured if c.bytes[key] <= limit]
    if not fits:
        smallest = min(measured, key=lambda c: c.bytes[key])
        raise JaxlmError(f"no layout fits the budget of {budget:,} bytes with {RESIDENT_WORDS[resident]}: "
                         f"the smallest is {smallest.name} at {smallest.bytes[key]:,} bytes")
    if max_error is not None:
        bound, rule = {"shaded_dlog2": max_error}, "fewest bytes within the bound"
        chosen = _fewest_bytes_within(fits, bound, key, assessed)
    else:
        # The default weighs a relative change in bytes as much as one in error: least
        # error x bytes, among candidates whose worst map is no further from the mean than
        # BALANCE x (or identity's own ratio); a budget alone: least error.
        bound = {"worst_vs_mean_lighting": max(BALANCE, identity["worst_vs_mean_lighting"])} if default else None
        rule = ("least shaded error x bytes within identity's bytes" if default
                else "least shaded error within the budget")
        score = (lambda c: _error(c) * c.bytes[key]) if default else _error
        chosen = _least_score(fits, key, assessed, score, bound)
    if chosen is None:
        best = min((c for c in fits if c.report is not None), key=_error)
        raise JaxlmError(f"no layout within {'the budget' if budget is not None else 'any size'} reaches a "
                         f"shaded error of {max_error:g}: the least is {_error(best):.5f} ({best.name})")
    shipped = encoded(chosen)   # identity, if chosen on its estimate, is encoded here
    record = {"resident": resident, "budget": budget, "max_error": max_error, "limit_bytes": None if
              np.isinf(limit) else int(limit), "bound": bound, "eps_tried": list(eps_grid), "rule": rule,
              "chosen": chosen.name, "candidates": [_candidate_record(c, key, limit, chosen, identity) for c in candidates]}
    stages = Stages("jaxlm optimize (choice)", log=log, on_stage=on_stage)
    for line in _choice_lines(record, key):
        stages.say(line)
    shipped.report["choice"] = record
    return shipped


def _finest_fitting(candidates: list, measure, key: str, limit: float) -> None:
    """Merge as few of one layout's candidates (finest eps first) as it takes to find the finest
    that fits within limit, and keep its merge alone: the finest (it fits: done), then the
    coarsest (it does not: none does), then halving the candidates between the coarsest known
    to be over and the finest known to fit. A wider rule merges more, so the bytes fall as eps
    grows. At most 2 + ceil(log2(len - 1)) merges, one or two in the common cases: trying each
    eps in turn took up to len, and at 12 M texels one merge takes minutes (the optimized
    layout's indirection alone is 4/5 of identity's bytes with one config resident: it fits
    only where its merged texels are at most a fifth of the atlas's pixels)."""
    def fits(i: int) -> bool:
        measure(candidates[i], keep=True)
        return candidates[i].bytes[key] <= limit

    if fits(0) or len(candidates) == 1 or not fits(len(candidates) - 1):
        return
    over, fitting = 0, len(candidates) - 1
    while fitting - over > 1:
        middle = (over + fitting) // 2
        if fits(middle):
            candidates[fitting].merge = None    # a finer eps fits: the coarser one is not encoded
            fitting = middle
        else:
            over = middle


def _error(c: Candidate) -> float:
    """A candidate's shaded error (the render-error proxy, worse config)."""
    return c.report["shaded_dlog2"]["max"]


def _meets(report: dict, bound: dict) -> bool:
    """Whether a report is within every entry of the bound (shaded_dlog2: its "max")."""
    values = {"shaded_dlog2": report["shaded_dlog2"]["max"], "worst_vs_mean_lighting": report["worst_vs_mean_lighting"]}
    return all(values[k] <= v for k, v in bound.items())


def _fewest_bytes_within(fits: list, bound: dict, key: str, assessed) -> Candidate | None:
    """The first of the fitting candidates, in order of bytes (finer eps first), whose report
    (assessed(candidate): encoded, or estimated) meets the bound; None if none does."""
    for c in sorted(fits, key=lambda c: (c.bytes[key], c.eps)):
        if _meets(assessed(c), bound):
            return c
    return None


def _least_score(fits: list, key: str, assessed, score, bound: dict | None) -> Candidate:
    """Of each layout's finest fitting eps (a coarser eps of a layout merges more: not more
    accurate), the candidate of least score(candidate) (fewer bytes on a tie) among those
    meeting the bound (identity, at the finest eps, always does)."""
    finest = {}
    for c in fits:
        if c.layout not in finest or c.eps < finest[c.layout].eps:
            finest[c.layout] = c
    ok = [c for c in finest.values() if _meets(assessed(c), bound or {})]
    return min(ok, key=lambda c: (score(c), c.bytes[key]))


def _candidate_record(c: Candidate, key: str, limit: float, chosen: Candidate, identity: dict) -> dict:
    """What report.json "choice" keeps of a candidate: bytes where it was merged, and errors
    where it was encoded."""
    record = {"name": c.name, "layout": c.layout, "eps": c.eps, "merged": c.bytes is not None, key: None,
              "vs_identity": None, "fits": None, "encoded": c.optimized is not None, "chosen": c is chosen,
              "estimated": None if c.estimate is None else c.estimate["estimated"]}
    if c.bytes is not None:
        record.update({key: c.bytes[key], "vs_identity": c.bytes[key] / identity["bytes"][key.replace("total", "identity")],
                       "fits": bool(c.bytes[key] <= limit)})
    if c.report is not None:
        r = c.report if c.estimate is None else c.estimate   # the rule read the estimate
        record.update(shaded_dlog2=r["shaded_dlog2"]["max"], mean_rmsle_lighting=r["mean_rmsle_lighting"],
                      worst_rmsle_lighting=r["worst_rmsle_lighting"], worst_map_lighting=r["worst_map_lighting"])
    return record


def _choice_lines(record: dict, key: str) -> list[str]:
    """One line per candidate of a report.json "choice" record, then what was chosen and why."""
    lines = []

    def same_layout(c: dict) -> list:
        return [o for o in record["candidates"] if o["layout"] == c["layout"]]

    for c in record["candidates"]:
        if not c["merged"]:
            finer_fits = any(o["merged"] and o["fits"] and o["eps"] < c["eps"] for o in same_layout(c))
            why = "fits at a finer eps" if finer_fits else "is over the byte limit at a coarser eps"
            lines.append(f"candidate {c['name']}: not merged ({c['layout']} {why})")
            continue
        head = f"candidate {c['name']}: {c[key]:,} bytes with {RESIDENT_WORDS[record['resident']]} ({c['vs_identity']:.1%} of identity)"
        if "shaded_dlog2" in c:
            tail = (f"shaded error {c['shaded_dlog2']:.5f}, lighting RMSLE mean {c['mean_rmsle_lighting']:.5f}, "
                    f"worst {c['worst_map_lighting']} {c['worst_rmsle_lighting']:.5f}")
            if c["estimated"]:
                e = c["estimated"]
                tail += f" (estimated on {e['blocks']:,} of its {e['of_blocks']:,} blocks, {e['texels']:,} texels)"
        else:
            tail = "over the byte limit, not encoded" if not c["fits"] else "not encoded (not needed by the rule)"
        lines.append(f"{head}: {tail}{' <- chosen' if c['chosen'] else ''}")
    bound = "" if not record["bound"] else " (" + ", ".join(f"{k} <= {v:.5f}" for k, v in record["bound"].items()) + ")"
    limit = "no byte limit" if record["limit_bytes"] is None else f"at most {record['limit_bytes']:,} bytes"
    lines.append(f"chose {record['chosen']}: {record['rule']}{bound}, {limit}")
    return lines


def _merge_stage(baked: Baked, stages: Stages, *, layout: str, eps: float, abs_tol: float, method: str,
                 seed: int, progress: bool) -> tuple[Merged, BlockSharing | None]:
    """The merge stage of one layout, timed in `stages`: (Merged, the BlockSharing for the
    blocks layout else None)."""
    if layout == BLOCKS:
        return stages.run("merge", share_blocks, baked, eps=eps, abs_tol=abs_tol, seed=seed, progress=progress)
    return stages.run("merge", _merge, baked.texels, layout=layout, method=method, eps=eps, abs_tol=abs_tol,
                      seed=seed, progress=progress), None


def encoder_reads(baked: Baked, packing: Packing, layout: str) -> texel_refine.Reads:
    """The runtime's reads of a layout's packed atlas (jaxlm.bc.texel_refine): every texel and
    its 8 neighbours (the padding pixels taps beside a chart read), through the indirection
    (identity: the rounded-up atlas itself). Not `tapped_pixels`, which rasterizes the mesh
    again (11 s of a 2048² bake): on the GI crop of benchmarks/refine.py it gives 42,364 reads
    to these 41,783 and the same render error (0.02547)."""
    w, h = packing.size if packing.indirection is None else baked.atlas_size
    readable = shared.reachable_pixels(baked.texel_xy, np.zeros((h, w), bool), (w, h), (w, h))
    return texel_refine.runtime_reads(baked.texel_xy, readable, packing.size, packing.indirection, layout)


def _optimize(baked: Baked, stages: Stages, *, layout: str, eps: float, abs_tol: float, method: str,
              seed: int, progress: bool, merge: tuple | None = None) -> Optimized:
    """One layout of `optimize` (checked options, validated non-empty baked), timed in `stages`;
    merge: (Merged, BlockSharing or None, seconds) of this layout's merge stage already run
    with these options (`choose`), else None."""
    texels = baked.texels
    n = len(texels)
    if merge is None:
        merged, sharing = _merge_stage(baked, stages, layout=layout, eps=eps, abs_tol=abs_tol, method=method,
                                       seed=seed, progress=progress)
    else:
        merged, sharing, stages.seconds["merge"] = merge
    if layout == BLOCKS:
        packing = stages.run("blocks", block_packing, merged, baked, sharing)
    else:
        packing = stages.run("blocks", _blocks, merged, baked, layout, progress)
    m = len(merged.merged)
    stages.say(f"merge: N={n} M={m} reduction={1 - m / n:.2%} ({stages.seconds['merge']:.1f} s)")
    remap_xy, (w, h), indirection = packing.remap_xy, packing.size, packing.indirection
    stages.say(f"blocks: atlas {w}x{h} ({stages.seconds['blocks']:.1f} s)")

    stages.seconds["encode"] = 0.0
    with stages.stage("encode"):
        reads = encoder_reads(baked, packing, layout)
    encoded, textures, decoded_luminance = _encode_maps(baked, packing.values, packing.source, reads, remap_xy,
                                                        None, stages, progress)
    shaded = stages.run("shaded_errors", shaded_errors, baked, decoded_luminance)
    id_w, id_h = round_up4(baked.atlas_size)
    ind_bytes = 0 if indirection is None else indirection[..., 0].size * INDIRECTION_TEXEL_BYTES
    sizes = residency_bytes({t: v["bytes"] for t, v in textures.items()}, ind_bytes, id_w * id_h)
    stages.seconds["total"] = stages.total()
    report = {
        "baked": baked.source, "layout": layout, "method": {IDENTITY: None, BLOCKS: BLOCK_MERGE_METHOD}.get(layout, method),
        "seed": seed, "eps": eps, "abs_tol": abs_tol,
        "N": n, "M": m, "reduction": 1 - m / n,
        "atlas_size": [w, h], "baked_atlas_size": [int(s) for s in baked.atlas_size],
        "bytes": {"raw_float32": n * N_CHANNELS * 4, **sizes},
        **summarize(textures), "worst_map_lighting": worst_map(textures), "shaded_dlog2": shaded,
        "textures": textures, "times_s": stages.seconds,
        "merge": merged.stats, "blocks": packing.stats,
    }
    stages.say(f"{bytes_summary(sizes)}; {balance_summary(report)}; shaded error {shaded['max']:.5f}; "
               f"total {stages.seconds['total']:.1f} s")
    return Optimized(merged, remap_xy, np.array([w, h], np.int32), encoded, report, source="jaxlm optimize",
                     indirection=indirection)


def _encode_maps(baked: Baked, values: np.ndarray, source: np.ndarray, reads: texel_refine.Reads,
                 remap_xy: np.ndarray, rows: np.ndarray | None, stages: Stages, progress: bool):
    """Encode the ten maps of a packed atlas, each pixel p holding values[source[p]] (values
    float32 (R, 30), source int64 (H', W')), the lighting maps fitted to `reads` (every texel
    and padding tap that reads them, jaxlm.bc.texel_refine), and measure them at the baked
    texels `rows` (int (n,), None: all N), each decoded at its remap_xy int32 (n, 2). Returns
    (encoded: name -> EncodedTexture, textures: name -> report.json "textures" entry,
    decoded_luminance: config -> float64 (n,), for `shaded_errors`), timing "encode" and
    "decode_errors" in stages."""
    texels = baked.texels
    measured = texels if rows is None else texels[rows]
    encoded, textures = {}, {}
    decoded_luminance = {config: np.zeros(len(measured)) for config in CONFIGS}
    stages.seconds.setdefault("encode", 0.0)
    stages.seconds["decode_errors"] = 0.0
    with stages.stage("encode"):
        weights = texel_refine.read_weights(reads)
    for name in tqdm(TEXTURES, desc="encode", unit="texture", disable=None if progress else True):
        direction, columns = is_direction(name), texture_columns(name)
        with stages.stage("encode"):
            image = values[:, columns][source]                                   # (H', W', 3)
            if direction:
                enc = bc.encode_texture(image, kind="direction")
            else:
                enc = texel_refine.encode_read(image, texels[:, columns][reads.rows], reads, weights)
        with stages.stage("decode_errors"):
            decoded = bc.decode_texture(enc)[remap_xy[:, 1], remap_xy[:, 0]]
            textures[name] = {"format": int(enc.dxgi_format), "bytes": int(enc.data.size),
                              **texture_errors(decoded, measured[:, columns], direction),
                              "replaced": dict(enc.stats)}  # values BC could not hold (see jaxlm.bc)
            config, kind = name.split("_")
            if kind in BASIS_MAPS:
                decoded_luminance[config] += basis_luminance(decoded)
        encoded[name] = enc
        stages.say(f"encode {name}: format {enc.dxgi_format}, rmsle={textures[name]['rmsle']:.5f}")
    return encoded, textures, decoded_luminance


def identity_estimate(baked: Baked, stages: Stages, n_blocks: int, seed: int) -> dict:
    """The identity layout's report entries that `choose` reads (exact bytes; textures, their
    summary and shaded_dlog2 estimated), from a seeded sample of n_blocks of its 4x4 blocks
    that hold texels. The sampled blocks are laid side by side in a smaller atlas and encoded
    there as `_optimize` encodes them: the same pixels, reads and encoder, and a BC block
    depends on its own 16 pixels alone (the lighting encoder's weight scale, the mean over
    the pixels read, is the sample's). The errors are those of the texels in the sampled
    blocks; report["estimated"] says how many."""
    full_source, (w, h) = identity_layout(baked.texel_xy, baked.atlas_size)
    texel_xy = np.asarray(baked.texel_xy, np.int64)
    packing = Packing(full_source, baked.texels, texel_xy.astype(np.int32), (w, h), None, {})
    bw = w // 4
    block, _ = shared.texel_blocks(texel_xy, bw)
    live = np.unique(block)
    picked = np.sort(np.random.default_rng(seed).choice(live, size=min(n_blocks, len(live)), replace=False))
    gw = int(np.ceil(np.sqrt(len(picked))))
    gh = -(-len(picked) // gw)
    slot = np.full(bw * (h // 4), -1, np.int64)
    slot[picked] = np.arange(len(picked))

    def sampled(x, y):   # atlas pixels of picked blocks -> pixels of the sample atlas
        j = slot[(y // 4) * bw + x // 4]
        return 4 * (j % gw) + x % 4, 4 * (j // gw) + y % 4

    in_sample = np.concatenate([picked, np.full(gw * gh - len(picked), picked[0])])   # the last row's gaps
    source = bc.blocks_to_image(bc.image_to_blocks(full_source[..., None])[in_sample], 4 * gh, 4 * gw)[..., 0]
    with stages.stage("encode"):
        reads = encoder_reads(baked, packing, IDENTITY)
        x, y = reads.pixel % w, reads.pixel // w
        keep = slot[(y // 4) * bw + x // 4] >= 0
        sx, sy = sampled(x[keep], y[keep])
        reads = texel_refine.Reads(reads.rows[keep], sy * 4 * gw + sx, (4 * gw, 4 * gh),
                                   None if reads.weight is None else reads.weight[keep])
    rows = np.flatnonzero(slot[block] >= 0)
    remap_xy = np.stack(sampled(texel_xy[rows, 0], texel_xy[rows, 1]), axis=1)
    _, textures, decoded_luminance = _encode_maps(baked, packing.values, source, reads, remap_xy, rows, stages,
                                                  progress=False)
    sizes = packed_bytes(baked, IDENTITY, None, None)
    for t in textures.values():
        t["bytes"] = sizes["bc"] // len(TEXTURES)
    shaded = stages.run("shaded_errors", shaded_errors, baked, decoded_luminance, rows=rows)
    return {"layout": IDENTITY, "bytes": sizes, **summarize(textures), "worst_map_lighting": worst_map(textures),
            "shaded_dlog2": shaded, "textures": textures,
            "estimated": {"blocks": len(picked), "of_blocks": len(live), "texels": len(rows)}}


def optimize_file(baked_path: str | os.PathLike, out_dir: str | os.PathLike, *, force: bool = False,
                  **options) -> Optimized:
    """`jaxlm optimize`: check OUT (the output policy), Baked.load, `optimize` (options are
    its), then save OUT/ atomically."""
    check_output(out_dir, inputs=[baked_path], kind=KIND, force=force, what="-o")
    baked = Baked.load(baked_path)
    baked.source = str(os.path.abspath(baked_path))
    optimized = optimize(baked, **options)
    optimized.save(out_dir, force=force)
    return optimized
