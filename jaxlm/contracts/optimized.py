"""`Optimized`: what `jaxlm optimize` makes, in memory and as the OUT/ folder.

OUT/ holds {hq,lq}_{dir,dom,b0,b1,b2}.dds (DX10 header), optimized.npz (group, merged,
remap_xy, atlas_size, eps, abs_tol) and report.json. `save` writes all of it or nothing.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxlm.contracts.channels import TEXTURES, is_direction
from jaxlm.contracts.dds import EncodedTexture, decode_dds, dds_bytes, read_dds, write_dds
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_dir, check_output, load_npz, save_npz, write_json
from jaxlm.contracts.merged import Merged

KIND = "optimize"   # the OUTPUT_MARK kind of an OUT/ folder


@dataclass
class Optimized:
    """A merged, packed and block-compressed lightmap.

    merged: the texel groups (Merged); remap_xy int32 (N, 2): the pixel of the packed atlas
    that holds each input texel's value; atlas_size int32 (2,): (W', H'), multiples of 4;
    textures: TEXTURES name -> EncodedTexture of the packed atlas; report: the figures of
    report.json (sizes, errors, times).
    """

    merged: Merged
    remap_xy: np.ndarray
    atlas_size: np.ndarray
    textures: dict[str, EncodedTexture]
    report: dict = field(default_factory=dict)
    source: str = "optimized data"

    @property
    def group(self) -> np.ndarray:
        return self.merged.group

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
            for name in TEXTURES:
                write_dds(tmp / f"{name}.dds", self.textures[name])
            save_npz(tmp / "optimized.npz", {"group": self.merged.group, "merged": self.merged.merged,
                                             "remap_xy": self.remap_xy, "atlas_size": self.atlas_size,
                                             "eps": np.float64(self.merged.eps),
                                             "abs_tol": np.float64(self.merged.abs_tol)})
            if "bytes" in self.report:
                self.report["bytes"]["dds_files"] = sum((tmp / f"{n}.dds").stat().st_size for n in TEXTURES)
            times = self.report.setdefault("times_s", {})
            times["write"] = time.perf_counter() - start
            times["total"] = times.get("total", 0.0) + times["write"]
            write_json(tmp / "report.json", _jsonable(self.report))

    @classmethod
    def load(cls, out_dir: str | os.PathLike) -> "Optimized":
        """Read and validate an OUT/ folder; JaxlmError naming the file and the problem."""
        out = Path(out_dir)
        data = load_npz(out / "optimized.npz", {"group": (None,), "merged": (None, None), "remap_xy": (None, 2),
                                                "atlas_size": (2,), "eps": (), "abs_tol": ()})
        merged = Merged(data["group"], data["merged"], float(data["eps"]), float(data["abs_tol"]),
                        source=str(out / "optimized.npz"))
        try:
            report = json.loads((out / "report.json").read_text())
        except (OSError, ValueError) as e:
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
        optimized = cls(merged, data["remap_xy"], data["atlas_size"], textures, report, source=str(out))
        optimized.validate()
        return optimized

    def validate(self) -> None:
        """Raise JaxlmError unless the groups are valid, remap_xy int (N, 2) lies inside an
        atlas_size of positive multiples of 4, and every texture has that size."""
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
