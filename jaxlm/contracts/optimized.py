"""`Optimized`: what `jaxlm optimize` makes, in memory and as the OUT/ folder.

OUT/ holds {hq,lq}_{dir,dom,b0,b1,b2}.dds (DX10 header), optimized.npz (group, merged,
remap_xy, atlas_size, eps, abs_tol), report.json and, for every layout but identity,
indirection.dds (the runtime's first fetch, docs/runtime.md):
- per texel (layouts "optimized", "sorted"): the original atlas (W×H) as R16G16_UINT, each
  pixel the packed-atlas pixel (x, y) of its texel, padding pixels pointing where their
  nearest covered pixel points;
- per block (layout "blocks"): one R16G16_UINT entry per 4×4 block of the original atlas,
  (ceil(W/4), ceil(H/4)) entries, each the packed block (bx, by); original pixel (x, y) lives
  at packed pixel (4 bx + x mod 4, 4 by + y mod 4). Blocks without a texel point at the
  packed copy of their own (dilated) content.
`save` writes all of it or nothing.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.channels import N_CHANNELS, TEXTURES, is_direction
from jaxlm.contracts.dds import (EncodedTexture, decode_dds, dds_bytes, read_dds, read_indirection, write_dds,
                                 write_indirection)
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_dir, check_output, load_npz, save_npz, write_json
from jaxlm.contracts.merged import Merged

KIND = "optimize"   # the OUTPUT_MARK kind of an OUT/ folder
INDIRECTION = "indirection.dds"
IDENTITY = "identity"   # the one layout that keeps every texel at its baked pixel (no indirection)
BLOCKS = "blocks"       # whole 4x4 blocks shared: the indirection has one entry per block
BLOCK_SIDE = 4          # a BC block's side, the blocks layout's indirection granule


def indirection_shape(layout, atlas_size) -> tuple[int, int]:
    """(rows, columns) of the indirection of `layout` for an original atlas (W, H): (H, W) per
    texel, (ceil(H/4), ceil(W/4)) for the blocks layout."""
    w, h = (int(s) for s in atlas_size)
    if layout == BLOCKS:
        return -(-h // BLOCK_SIDE), -(-w // BLOCK_SIDE)
    return h, w


def packed_pixels(indirection: np.ndarray, layout, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The packed-atlas pixel (px, py), int64 arrays shaped like x, of original pixels (x, y)
    (int arrays) through an indirection uint16 (rows, columns, 2) of `layout` (module doc)."""
    x, y = np.asarray(x, np.int64), np.asarray(y, np.int64)
    if layout == BLOCKS:
        entry = indirection[y // BLOCK_SIDE, x // BLOCK_SIDE].astype(np.int64)
        return entry[..., 0] * BLOCK_SIDE + x % BLOCK_SIDE, entry[..., 1] * BLOCK_SIDE + y % BLOCK_SIDE
    entry = indirection[y, x].astype(np.int64)
    return entry[..., 0], entry[..., 1]


def build_indirection(remap_xy: np.ndarray, texel_xy: np.ndarray, atlas_size) -> np.ndarray:
    """The indirection of a layout: uint16 (H, W, 2) over the original atlas size (W, H), each
    pixel the packed-atlas (x, y) of its texel (remap_xy int (N, 2) of texels at texel_xy int
    (N, 2)), an empty pixel that of its nearest covered pixel (fill_index). JaxlmError when a
    packed coordinate does not fit 16 bits."""
    if len(remap_xy) and int(remap_xy.max()) > np.iinfo(np.uint16).max:
        raise JaxlmError(f"packed atlas coordinate {int(remap_xy.max())} does not fit R16G16_UINT")
    return remap_xy[fill_index(texel_xy, atlas_size)].astype(np.uint16)


@dataclass
class Optimized:
    """A merged, packed and block-compressed lightmap.

    merged: the texel groups (Merged); remap_xy int32 (N, 2): the pixel of the packed atlas
    that holds each input texel's value; atlas_size int32 (2,): (W', H'), multiples of 4;
    textures: TEXTURES name -> EncodedTexture of the packed atlas; report: the figures of
    report.json (sizes, errors, times; "layout" names the layout); indirection: uint16
    (H, W, 2) over the original atlas (build_indirection), or per 4x4 block for the blocks
    layout (indirection_shape), None for the identity layout only.
    """

    merged: Merged
    remap_xy: np.ndarray
    atlas_size: np.ndarray
    textures: dict[str, EncodedTexture]
    report: dict = field(default_factory=dict)
    source: str = "optimized data"
    indirection: np.ndarray | None = None

    @property
    def group(self) -> np.ndarray:
        return self.merged.group

    @property
    def layout(self) -> str | None:
        """The layout report.json names (None when it names none)."""
        return self.report.get("layout")

    def decode(self, texture: str) -> np.ndarray:
        """Texture `texture` (TEXTURES) decoded by imagecodecs (independent of jaxlm's own
        decoder): float32 (H', W', 3) in value space."""
        enc = self.textures[texture]
        return decode_dds(dds_bytes(enc.data, enc.width, enc.height, enc.dxgi_format),
                          f"{self.source}: {texture}.dds")

    def save(self, out_dir: str | os.PathLike, force: bool = False) -> None:
        """Write OUT/ atomically (a folder that appears whole or not at all). It replaces only
        a previous `jaxlm optimize` output or an empty folder unless `force` (check_output).
        Adds the written DDS bytes to report["bytes"]["dds_files"] and the write time to
        report["times_s"]."""
        self.validate()
        check_output(out_dir, kind=KIND, force=force)
        start = time.perf_counter()
        with atomic_dir(out_dir, KIND) as tmp:
            files = [f"{name}.dds" for name in TEXTURES]
            for name in TEXTURES:
                write_dds(tmp / f"{name}.dds", self.textures[name])
            if self.indirection is not None:
                write_indirection(tmp / INDIRECTION, self.indirection)
                files.append(INDIRECTION)
            save_npz(tmp / "optimized.npz", {"group": self.merged.group, "merged": self.merged.merged,
                                             "remap_xy": self.remap_xy, "atlas_size": self.atlas_size,
                                             "eps": np.float64(self.merged.eps),
                                             "abs_tol": np.float64(self.merged.abs_tol)})
            if "bytes" in self.report:
                self.report["bytes"]["dds_files"] = sum((tmp / f).stat().st_size for f in files)
            times = self.report.setdefault("times_s", {})
            times["write"] = time.perf_counter() - start
            times["total"] = times.get("total", 0.0) + times["write"]
            write_json(tmp / "report.json", _jsonable(self.report))

    @classmethod
    def load(cls, out_dir: str | os.PathLike) -> "Optimized":
        """Read and validate an OUT/ folder; JaxlmError naming the file and the problem."""
        out = Path(out_dir)
        data = load_npz(out / "optimized.npz", {"group": (None,), "merged": (None, N_CHANNELS), "remap_xy": (None, 2),
                                                "atlas_size": (2,), "eps": (), "abs_tol": ()})
        for key in ("eps", "abs_tol"):
            if not np.issubdtype(data[key].dtype, np.floating):
                raise JaxlmError(f"{out / 'optimized.npz'}: '{key}' must be a float, got {data[key].dtype}")
        merged = Merged(data["group"], data["merged"], float(data["eps"]), float(data["abs_tol"]),
                        source=str(out / "optimized.npz"))
        try:
            report = json.loads((out / "report.json").read_text())
        except (OSError, ValueError, RecursionError) as e:
            raise JaxlmError(f"{out / 'report.json'}: unreadable ({e})") from None
        if not isinstance(report, dict):
            raise JaxlmError(f"{out / 'report.json'}: expected a JSON object")
        textures = {}
        for name in TEXTURES:
            path = out / f"{name}.dds"
            try:
                blob = path.read_bytes()
            except OSError as e:
                raise JaxlmError(f"{path}: unreadable ({e.strerror})") from None
            textures[name] = read_dds(blob, "direction" if is_direction(name) else "lighting", str(path))
        optimized = cls(merged, data["remap_xy"], data["atlas_size"], textures, report, source=str(out),
                        indirection=load_indirection(out, report.get("layout")))
        optimized.validate()
        return optimized

    def validate(self) -> None:
        """Raise JaxlmError unless the groups are valid, remap_xy int (N, 2) lies inside an
        atlas_size of positive multiples of 4, every texture has that size, and the indirection
        (present unless the layout is identity) is uint16 (rows, columns, 2) pointing inside
        the atlas (per block: whole blocks inside it)."""
        self.merged.validate()
        where, xy, size = self.source, self.remap_xy, self.atlas_size
        n = len(self.merged.group)
        if xy.shape != (n, 2) or not np.issubdtype(xy.dtype, np.integer):
            raise JaxlmError(f"{where}: 'remap_xy' must be int (N, 2) with N = {n}, got {xy.dtype} {xy.shape}")
        if size.shape != (2,) or not np.issubdtype(size.dtype, np.integer) or (size < 4).any() or (size % 4).any():
            raise JaxlmError(f"{where}: 'atlas_size' must be 2 positive multiples of 4, got {size.tolist()}")
        if n and ((xy < 0).any() or (xy >= size).any()):
            raise JaxlmError(f"{where}: 'remap_xy' points outside the {size[0]}x{size[1]} atlas")
        missing = [t for t in TEXTURES if t not in self.textures]
        if missing:
            raise JaxlmError(f"{where}: no texture {', '.join(missing)}")
        for name in TEXTURES:
            enc = self.textures[name]
            if (enc.width, enc.height) != tuple(int(s) for s in size):
                raise JaxlmError(f"{where}: {name} is {enc.width}x{enc.height}, the atlas {size[0]}x{size[1]}")
        self._validate_indirection()

    def _validate_indirection(self) -> None:
        """The indirection part of `validate`."""
        where, ind, size = self.source, self.indirection, self.atlas_size
        if ind is None:
            if self.layout != IDENTITY:
                raise JaxlmError(f"{where}: no {INDIRECTION} (only the identity layout ships without one; "
                                 f"this is layout {self.layout!r})")
            return
        if ind.dtype != np.uint16 or ind.ndim != 3 or ind.shape[2] != 2:
            raise JaxlmError(f"{where}: {INDIRECTION} must be uint16 (H, W, 2), got {ind.dtype} {ind.shape}")
        limit = size // BLOCK_SIDE if self.layout == BLOCKS else size
        if ind.size and (ind[..., 0].max() >= limit[0] or ind[..., 1].max() >= limit[1]):
            raise JaxlmError(f"{where}: {INDIRECTION} points outside the {size[0]}x{size[1]} packed atlas")

    def check_baked(self, baked) -> None:
        """Raise JaxlmError unless this output belongs to `baked` (a jaxlm.contracts.baked.Baked):
        one group per baked texel, and an indirection of the baked atlas's size (per texel or per
        block, indirection_shape) that sends every texel's pixel to its remap_xy (identity: the
        texels stay at their baked pixels)."""
        self.merged.validate(n_texels=len(baked))
        w, h = (int(s) for s in baked.atlas_size)
        xy = np.asarray(baked.texel_xy, np.int64)
        if self.indirection is None:
            if not np.array_equal(self.remap_xy, xy):
                raise JaxlmError(f"{self.source}: an identity layout whose remap_xy is not {baked.source}'s texel_xy")
            return
        rows, columns = indirection_shape(self.layout, baked.atlas_size)
        if self.indirection.shape[:2] != (rows, columns):
            per = " blocks" if self.layout == BLOCKS else ""
            raise JaxlmError(f"{self.source}: {INDIRECTION} is {self.indirection.shape[1]}x{self.indirection.shape[0]}"
                             f"{per}, the baked atlas of {baked.source} is {w}x{h} ({columns}x{rows}{per})")
        px, py = packed_pixels(self.indirection, self.layout, xy[:, 0], xy[:, 1])
        if not (np.array_equal(px, self.remap_xy[:, 0]) and np.array_equal(py, self.remap_xy[:, 1])):
            raise JaxlmError(f"{self.source}: {INDIRECTION} disagrees with remap_xy at the baked texels")


def load_indirection(out: Path, layout) -> np.ndarray | None:
    """OUT/indirection.dds as uint16 (H, W, 2); None when absent and the layout is identity
    (JaxlmError when absent otherwise, or unreadable)."""
    path = out / INDIRECTION
    if not path.exists() and layout == IDENTITY:
        return None
    try:
        blob = path.read_bytes()
    except OSError as e:
        raise JaxlmError(f"{path}: unreadable ({e.strerror}); every layout but identity needs it "
                         f"(re-run jaxlm optimize)") from None
    return read_indirection(blob, str(path))


def _jsonable(obj):
    """Numpy scalars and arrays inside dicts/lists -> plain Python for json."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
