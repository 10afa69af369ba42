"""`jaxlm verify baked.npz OUT`: re-check an optimize output independently of its writer.

Checks, each failure one line in the returned list:
- optimized.npz: keys, shapes, dtypes, finiteness, atlas_size multiples of 4;
- the merge rule: jaxlm.merging.criterion.validate(texels, group, eps, abs_tol, merged);
- the remap: inside the atlas; all members of a group on one pixel; distinct groups on
  distinct pixels (group -> pixel is injective);
- the DDS files: present, decoded by imagecodecs.dds_decode (bcdec, not jaxlm's decoder),
  atlas-sized, DX10 format 95 for lighting and 96 or 98 for directions;
- indirection.dds (every layout but identity): R16G16_UINT of the baked atlas size (per
  texel, or per 4x4 block for the blocks layout), inside the packed atlas, sending every
  baked texel to its remap_xy; a per-texel one equal pixel by pixel to the indirection
  rebuilt from remap_xy and the baked texel_xy (padding too); a missing one, or one of
  another size, is a JaxlmError (the output cannot be sampled at all);
- the errors: recomputed from those decodes against the baked texels (jaxlm.pipeline's
  definitions) and compared with report.json, as are N, M, formats and byte counts (payload, indirection, resident totals).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import N_CHANNELS, TEXTURES, is_direction, texture_columns
from jaxlm.contracts.dds import DIRECTION_FORMATS, HEADER_BYTES, LIGHTING_FORMATS, decode_dds, dds_format
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import load_npz
from jaxlm.contracts.optimized import (BLOCK_SIDE, BLOCKS, INDIRECTION, build_indirection, indirection_shape,
                                       load_indirection, packed_pixels)
from jaxlm.merging import criterion
from jaxlm.pipeline import residency_bytes, round_up4, summarize, texture_errors

RTOL = 1e-4  # report.json vs recomputed errors: same definitions, only summation order differs


def _object(value) -> dict:
    """A report.json member that should be an object, or {} (its checks then report it)."""
    return value if isinstance(value, dict) else {}


def _close(a: float, b, rtol: float = RTOL) -> bool:
    return isinstance(b, (int, float)) and abs(a - b) <= rtol * max(abs(a), abs(b)) + 1e-9


def check_remap(group: np.ndarray, remap_xy: np.ndarray, n_groups: int, size) -> list[str]:
    """Remap problems: out of range, a group on several pixels, two groups on one pixel."""
    w, h = (int(s) for s in size)
    x, y = remap_xy[:, 0].astype(np.int64), remap_xy[:, 1].astype(np.int64)
    outside = (x < 0) | (x >= w) | (y < 0) | (y >= h)
    if outside.any():
        return [f"remap_xy: {int(outside.sum())} texels outside the {w}x{h} atlas (first row {int(np.argmax(outside))})"]
    problems = []
    pixel = y * w + x
    first = np.full(n_groups, -1, np.int64)
    first[group[::-1]] = pixel[::-1]                 # pixel of each group's first member
    split = pixel != first[group]
    if split.any():
        problems.append(f"remap_xy: {int(split.sum())} texels lie on a different pixel than their "
                        f"group's first member (first row {int(np.argmax(split))})")
    used = first[first >= 0]
    if len(np.unique(used)) != len(used):
        problems.append(f"remap_xy: {len(used) - len(np.unique(used))} pixels hold more than one group")
    return problems


def read_indirection_for(out: Path, layout, baked: Baked) -> np.ndarray | None:
    """OUT/indirection.dds as uint16 (rows, columns, 2), None for an identity layout without
    one. JaxlmError when it is missing (another layout), unreadable, or not of the baked
    atlas's size (indirection_shape of the layout)."""
    indirection = load_indirection(out, layout)
    w, h = (int(s) for s in baked.atlas_size)
    rows, columns = indirection_shape(layout, baked.atlas_size)
    if indirection is not None and indirection.shape[:2] != (rows, columns):
        per = f" (per 4x4 block: {columns}x{rows})" if layout == BLOCKS else ""
        raise JaxlmError(f"{out / INDIRECTION}: {indirection.shape[1]}x{indirection.shape[0]}, "
                         f"the baked atlas is {w}x{h}{per}")
    return indirection


def check_indirection(indirection: np.ndarray | None, layout, baked: Baked, remap_xy: np.ndarray,
                      size) -> list[str]:
    """Problems of an indirection (uint16 (rows, columns, 2) or None) of `layout`: inside the
    packed atlas `size`; a per-texel one equal pixel by pixel to the one rebuilt from remap_xy
    and the baked texel_xy, a per-block one sending each baked texel to its remap_xy."""
    if indirection is None:
        return []
    limit = np.asarray(size) // BLOCK_SIDE if layout == BLOCKS else np.asarray(size)
    if (indirection[..., 0] >= limit[0]).any() or (indirection[..., 1] >= limit[1]).any():
        return [f"{INDIRECTION}: points outside the {size[0]}x{size[1]} packed atlas"]
    if layout == BLOCKS:   # blocks no tap reads point anywhere: only the texels' packed pixels are fixed
        px, py = packed_pixels(indirection, layout, baked.texel_xy[:, 0], baked.texel_xy[:, 1])
        astray = (px != remap_xy[:, 0]) | (py != remap_xy[:, 1])
        return [f"{INDIRECTION}: sends {int(astray.sum())} baked texels elsewhere than remap_xy "
                f"(first row {int(np.argmax(astray))})"] if astray.any() else []
    wrong = (indirection != build_indirection(remap_xy, baked.texel_xy, baked.atlas_size)).any(axis=2)
    if wrong.any():
        y, x = np.argwhere(wrong)[0]
        return [f"{INDIRECTION}: {int(wrong.sum())} pixels differ from the indirection of remap_xy "
                f"(first at x={x}, y={y})"]
    return []


def verify(baked: Baked | str | os.PathLike, out_dir: str | os.PathLike) -> list[str]:
    """All problems found in OUT (empty when it is valid) against a Baked or a baked.npz path.
    JaxlmError when the baked data is unreadable or invalid, or when OUT lacks the indirection
    its layout needs or holds one of another size than the baked atlas."""
    baked = baked if isinstance(baked, Baked) else Baked.load(baked)
    texels = baked.texels
    n = len(texels)
    out = Path(out_dir)
    try:
        opt = load_npz(out / "optimized.npz", {"group": (n,), "merged": (None, N_CHANNELS),
                                               "remap_xy": (n, 2), "atlas_size": (2,),
                                               "eps": (), "abs_tol": ()})
    except JaxlmError as e:
        return [str(e)]
    try:
        report = json.loads((out / "report.json").read_text())
    except (OSError, ValueError, RecursionError) as e:
        return [f"{out / 'report.json'}: unreadable ({e})"]
    if not isinstance(report, dict):
        return [f"{out / 'report.json'}: expected a JSON object"]
    indirection = read_indirection_for(out, report.get("layout"), baked)
    group, merged, remap_xy, size = opt["group"], opt["merged"], opt["remap_xy"], opt["atlas_size"]
    problems = []
    if not np.issubdtype(group.dtype, np.integer) or not np.issubdtype(remap_xy.dtype, np.integer):
        return ["optimized.npz: group and remap_xy must be integer arrays"]
    if merged.dtype != np.float32 or not np.isfinite(merged).all():
        problems.append("optimized.npz: merged must be finite float32")
    if (size % 4).any() or (size < 4).any():
        return problems + [f"optimized.npz: atlas_size {size.tolist()} is not a positive multiple of 4"]
    problems += [f"optimized.npz: '{k}' must be a float, got {opt[k].dtype}" for k in ("eps", "abs_tol")
                 if not np.issubdtype(opt[k].dtype, np.floating)]
    problems += [f"report.json: {k} is {report.get(k)!r}, optimized.npz holds {float(opt[k])}" for k in ("eps", "abs_tol")
                 if np.issubdtype(opt[k].dtype, np.floating) and not _close(float(opt[k]), report.get(k))]
    if report.get("N") != n or report.get("M") != len(merged):
        problems.append(f"report.json: N, M = {report.get('N')}, {report.get('M')}; files hold {n}, {len(merged)}")
    try:
        violations = criterion.validate(texels, group, float(opt["eps"]), float(opt["abs_tol"]), merged=merged)
    except (JaxlmError, TypeError, ValueError) as e:  # a tampered eps may not even be a number
        violations = str(e)
    if violations:
        return problems + [f"merge rule: {violations}"]
    remap_problems = check_remap(group, remap_xy, len(merged), size)
    if remap_problems:  # the texture checks read through the remap
        return problems + remap_problems
    problems += check_indirection(indirection, report.get("layout"), baked, remap_xy, size)
    return problems + _check_textures(out, report, texels, remap_xy, size, indirection, baked.atlas_size)


def _check_textures(out: Path, report: dict, texels: np.ndarray, remap_xy: np.ndarray, size,
                    indirection: np.ndarray | None, baked_size) -> list[str]:
    """Decode every DDS with imagecodecs and compare formats, bytes (with the indirection's and
    the resident totals) and errors with report.json."""
    problems, found = [], {}
    reported = _object(report.get("textures"))
    w, h = (int(s) for s in size)
    for name in TEXTURES:
        path = out / f"{name}.dds"
        try:
            data = path.read_bytes()
        except OSError as e:
            problems.append(f"{path.name}: unreadable ({e.strerror})")
            continue
        fmt = dds_format(data)
        allowed = DIRECTION_FORMATS if is_direction(name) else LIGHTING_FORMATS
        if fmt not in allowed:
            problems.append(f"{path.name}: DXGI format {fmt}, expected one of {allowed} (DX10 header)")
            continue
        try:
            image = decode_dds(data, path.name)
        except JaxlmError as e:
            problems.append(str(e))
            continue
        if image.shape[:2] != (h, w):
            problems.append(f"{path.name}: {image.shape[1]}x{image.shape[0]}, optimized.npz says {w}x{h}")
            continue
        errors = texture_errors(image[remap_xy[:, 1], remap_xy[:, 0]], texels[:, texture_columns(name)],
                                is_direction(name))
        found[name] = errors
        want = _object(reported.get(name))
        if want.get("format") != fmt:
            problems.append(f"{path.name}: format {fmt}, report.json says {want.get('format')}")
        if want.get("bytes") != len(data) - HEADER_BYTES:
            problems.append(f"{path.name}: {len(data) - HEADER_BYTES} BC bytes, report.json says {want.get('bytes')}")
        for key, value in errors.items():
            if not _close(value, want.get(key)):
                problems.append(f"{path.name}: {key} is {value:.6g} decoded by imagecodecs, "
                                f"report.json says {want.get(key)}")
    if len(found) == len(TEXTURES):
        for key, value in summarize(found).items():
            if not _close(value, report.get(key)):
                problems.append(f"report.json: {key} is {report.get(key)}, recomputed {value:.6g}")
        id_w, id_h = round_up4(baked_size)
        ind_bytes = 0 if indirection is None else (out / INDIRECTION).stat().st_size - HEADER_BYTES
        sizes = residency_bytes({t: _object(reported.get(t)).get("bytes", 0) for t in TEXTURES}, ind_bytes,
                                id_w * id_h)
        reported_bytes = _object(report.get("bytes"))
        for key, value in sizes.items():
            if not _close(value, reported_bytes.get(key)):
                problems.append(f"report.json: bytes.{key} is {reported_bytes.get(key)}, the files give {value}")
    return problems

