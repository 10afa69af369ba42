"""`Baked`: the baked.npz contract (docs/contracts.md) as a dataclass with one validator.

Every command and library function that reads baked data goes through `Baked.load` or
`Baked.validate`, so a malformed file gives the same one-line error everywhere.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from jaxlm.contracts.channels import CHANNELS, CONFIGS, MAPS, N_CHANNELS
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import check_finite, load_npz, save_npz

MAX_ATLAS_SIDE = 1 << 16   # texel_xy and R16G16 indirections index pixels with 16 bits
# Optional per-texel arrays: key -> (trailing shape, dtype).
_PER_TEXEL = {"position": ((3,), np.float32), "normal": ((3,), np.float32),
              "basis": ((3, 3), np.float32), "face": ((), np.int32), "chart": ((), np.int32)}
# The mesh with its lightmap UVs: key -> (shape with None for the row count, dtype).
_MESH = {"mesh_vertices": ((3,), np.float32), "mesh_faces": ((3,), np.int32),
         "mesh_uv": ((2,), np.float32), "mesh_albedo": ((3,), np.float32),
         "mesh_light": ((), np.int32)}
# The denoiser's noise summary (`noise`, float32 (8, 5)): a row per colour map, a column per
# statistic of the relative standard error over lit texels (NaN where none was measured), and
# the share of lit texels kept as sampled
NOISE_MAPS = tuple(f"{c}.{m}" for c in CONFIGS for m in MAPS if m != "dir")
NOISE_STATS = ("before.median", "before.p90", "after.median", "after.p90", "kept")
_DTYPES = {"texels": np.float32, "texel_xy": np.int32, "atlas_size": np.int32, "noise": np.float32,
           **{k: d for k, (_, d) in {**_PER_TEXEL, **_MESH}.items()}}
_ORDER = ("texels", "channels", "position", "normal", "basis", "texel_xy", "atlas_size", "scene_json",
          "scene_name", "face", "chart", *_MESH, "noise")


@dataclass
class Baked:
    """A baked lightmap.

    texels float32 (N, 30): the channels of CHANNELS; texel_xy int32 (N, 2): the atlas pixel
    (x, y) of each texel; atlas_size int32 (2,): (W, H).
    Optional (None when absent): position, normal float32 (N, 3); basis float32 (N, 3, 3),
    basis[i, k] the RNM basis normal b_k; face, chart int32 (N,): the triangle and lightmap
    chart of each texel; scene_json: the scene as baked; scene_name: the built-in scene's
    name, "" for a scene file; the mesh with its lightmap UVs: mesh_vertices float32 (V, 3),
    mesh_faces int32 (F, 3), mesh_uv float32 (V, 2) in [0, 1], mesh_albedo float32 (F, 3),
    mesh_light int32 (F,) (the rect light a lamp face belongs to, else -1); noise float32 (8, 5):
    the denoiser's estimated noise, row m the colour map NOISE_MAPS[m], columns NOISE_STATS
    (median and p90 relative standard error before and after denoising, NaN where not
    measured, and the share of lit texels kept as sampled); absent when the denoiser did not
    run (and in files written before it was stored).
    source: where it was loaded from (for messages; not saved).
    """

    texels: np.ndarray
    texel_xy: np.ndarray
    atlas_size: np.ndarray
    position: np.ndarray | None = None
    normal: np.ndarray | None = None
    basis: np.ndarray | None = None
    face: np.ndarray | None = None
    chart: np.ndarray | None = None
    scene_json: str | None = None
    scene_name: str | None = None
    mesh_vertices: np.ndarray | None = None
    mesh_faces: np.ndarray | None = None
    mesh_uv: np.ndarray | None = None
    mesh_albedo: np.ndarray | None = None
    mesh_light: np.ndarray | None = None
    noise: np.ndarray | None = None
    source: str = "baked data"

    def __len__(self) -> int:
        return len(self.texels)

    @property
    def has_mesh(self) -> bool:
        """Whether the mesh with its lightmap UVs is present (needed to render)."""
        return self.mesh_vertices is not None and self.mesh_faces is not None and self.mesh_uv is not None

    def lamp_emission(self) -> dict[int, dict[str, np.ndarray | None]]:
        """What a rect light's own faces show, per light index in mesh_light and config:
        π·radiance float32 (3,) where the light is on in that config (a white surface lit that
        brightly), None where it is off (the lightmap shows there). Empty without lamps."""
        if self.mesh_light is None or not (self.mesh_light >= 0).any():
            return {}
        try:
            lights = json.loads(self.scene_json)["lights"]
        except (KeyError, TypeError, json.JSONDecodeError):
            return {}
        emission = {}
        for index in np.unique(self.mesh_light[self.mesh_light >= 0]).tolist():
            light = lights[index] if index < len(lights) else {}
            on = "radiance" in light
            emission[index] = {c: np.float32(np.pi) * np.asarray(light["radiance"], np.float32)
                               if on and c in light.get("configs", CONFIGS) else None for c in CONFIGS}
        return emission

    @classmethod
    def from_arrays(cls, arrays, source: str = "baked data") -> "Baked":
        """A validated Baked from a mapping of baked.npz keys (extra keys are ignored)."""
        keys = {f.name for f in fields(cls)} - {"source"}
        for key in ("texels", "texel_xy", "atlas_size"):
            if key not in arrays:
                raise JaxlmError(f"{source}: missing key '{key}'")
        values = {k: np.asarray(arrays[k]) for k in keys if k in arrays}
        for key in ("scene_json", "scene_name"):
            if key in values:
                if values[key].shape != () or values[key].dtype.kind != "U":
                    raise JaxlmError(f"{source}: '{key}' must be a string")
                values[key] = str(values[key][()])
        if "channels" in arrays and tuple(np.asarray(arrays["channels"]).reshape(-1).tolist()) != CHANNELS:
            raise JaxlmError(f"{source}: 'channels' is not jaxlm's 30-channel layout")
        baked = cls(**values, source=source)
        baked.validate()
        return baked

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Baked":
        """Read and validate a baked.npz; JaxlmError naming the file and the problem."""
        return cls.from_arrays(load_npz(path, {}), source=str(path))

    def arrays(self) -> dict[str, np.ndarray]:
        """The baked.npz members in the contract's order and dtypes (absent ones left out)."""
        out = {}
        for key in _ORDER:
            value = np.array(CHANNELS) if key == "channels" else getattr(self, key)
            if value is None:
                continue
            dtype = _DTYPES.get(key)
            out[key] = np.array(value) if isinstance(value, str) else np.asarray(value, dtype)
        return out

    def save(self, path: str | os.PathLike) -> None:
        """Write baked.npz atomically (validated first)."""
        self.validate()
        save_npz(path, self.arrays())

    def validate(self) -> None:
        """Raise JaxlmError (naming self.source and the problem) unless every array has the
        contract's shape and dtype, texel_xy lies inside atlas_size, and the values are finite."""
        where = self.source
        texels, xy, size = self.texels, self.texel_xy, self.atlas_size
        if texels.ndim != 2 or texels.shape[1] != N_CHANNELS or texels.dtype != np.float32:
            raise JaxlmError(f"{where}: 'texels' has dtype {texels.dtype} and shape {texels.shape}, "
                             f"expected float32 (N, {N_CHANNELS})")
        n = len(texels)
        if xy.shape != (n, 2) or not np.issubdtype(xy.dtype, np.integer):
            raise JaxlmError(f"{where}: 'texel_xy' has dtype {xy.dtype} and shape {xy.shape}, expected int (N, 2) "
                             f"with N = {n}")
        if size.shape != (2,) or not np.issubdtype(size.dtype, np.integer) \
                or (size < 1).any() or (size > MAX_ATLAS_SIDE).any():
            raise JaxlmError(f"{where}: 'atlas_size' must be 2 ints in 1..{MAX_ATLAS_SIDE}, got {size.tolist()}")
        if n and ((xy < 0).any() or (xy >= size).any()):
            raise JaxlmError(f"{where}: 'texel_xy' lies outside atlas_size {size.tolist()}")
        check_finite(texels, f"{where}: 'texels'")
        for key, (trailing, dtype) in _PER_TEXEL.items():
            _check_array(self, key, (n, *trailing), dtype)
        n_vertices = None if self.mesh_vertices is None else len(self.mesh_vertices)
        n_faces = None if self.mesh_faces is None else len(self.mesh_faces)
        for key, (trailing, dtype) in _MESH.items():
            rows = n_vertices if key in ("mesh_vertices", "mesh_uv") else n_faces
            _check_array(self, key, (rows, *trailing), dtype)
        if self.mesh_faces is not None and len(self.mesh_faces):
            if n_vertices is None or self.mesh_faces.min() < 0 or self.mesh_faces.max() >= n_vertices:
                raise JaxlmError(f"{where}: 'mesh_faces' indexes vertices out of range")
        _check_noise(self)


def _check_noise(baked: Baked) -> None:
    """Check the optional noise summary: float (len(NOISE_MAPS), len(NOISE_STATS)), every value
    NaN (not measured) or finite and >= 0, the kept shares <= 1."""
    noise = baked.noise
    if noise is None:
        return
    shape = (len(NOISE_MAPS), len(NOISE_STATS))
    if noise.shape != shape or noise.dtype.kind != "f":
        raise JaxlmError(f"{baked.source}: 'noise' has dtype {noise.dtype} and shape {noise.shape}, "
                         f"expected float32 {shape}")
    known = noise[~np.isnan(noise)]
    if np.any(~np.isfinite(known) | (known < 0)) or np.any(noise[:, -1] > 1):
        raise JaxlmError(f"{baked.source}: 'noise' must hold relative standard errors >= 0 "
                         "(NaN: not measured) and kept shares in [0, 1]")


def _check_array(baked: Baked, key: str, shape: tuple, dtype) -> None:
    """Check optional array `key` of `baked` (if present) against shape (None: any rows) and
    dtype kind (floats: finite too)."""
    value = getattr(baked, key)
    if value is None:
        return
    want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
    if value.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, value.shape)):
        raise JaxlmError(f"{baked.source}: '{key}' has shape {value.shape}, expected {want}")
    if np.dtype(dtype).kind == "f":
        if value.dtype.kind != "f":
            raise JaxlmError(f"{baked.source}: '{key}' must be floating point, got {value.dtype}")
        check_finite(value, f"{baked.source}: '{key}'")
    elif not np.issubdtype(value.dtype, np.integer):
        raise JaxlmError(f"{baked.source}: '{key}' must be integer, got {value.dtype}")
