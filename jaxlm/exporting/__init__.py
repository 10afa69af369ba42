"""`jaxlm export`: the baked level and its lightmap as one glTF 2.0 binary (docs/export.md).

The GLB holds the baked mesh (lightmap UVs as TEXCOORD_1), the ten DDS maps of an OUT folder
and its indirection as MSFT_texture_dds images, the identity layout's maps for comparison,
optionally the float texels, and the JAXLM_lightmap root extension that says how they
combine. It is written atomically after the Khronos validator accepted it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_path, check_output
from jaxlm.contracts.optimized import IDENTITY, Optimized
from jaxlm.exporting.glb import GlbBuilder, buffer_view_bytes, read_glb
from jaxlm.exporting.lightmap import DDS_EXTENSION, EXTENSION, add_lightmap
from jaxlm.exporting.scene import add_mesh, check_exportable
from jaxlm.exporting.validate import Validation, find_validator, require_validator, validate_glb

__all__ = ["DDS_EXTENSION", "EXTENSION", "ExportResult", "VALIDATE", "buffer_view_bytes", "export",
           "export_file", "find_validator", "glb_bytes", "identity_for", "read_glb", "validate_glb"]

VALIDATE = ("auto", "always", "never")   # auto: when node and gltf-validator are installed


@dataclass(frozen=True)
class ExportResult:
    """What export wrote: the path, its size in bytes, the layouts it holds (their
    JAXLM_lightmap "layout" names) and the validator's verdict (None: not validated)."""

    path: Path
    size: int
    layouts: tuple[str, ...]
    validation: Validation | None


def identity_for(baked: Baked, shipped: Optimized, identity: Optimized | None,
                 log: Callable[[str], None] | None = None) -> Optimized | None:
    """The identity layout to export beside `shipped`: none when shipped is identity itself,
    `identity` when given (checked against `baked`), else encoded now (jaxlm.pipeline; a
    line to `log` first)."""
    if shipped.layout == IDENTITY:
        return None
    if identity is None:
        from jaxlm.pipeline import optimize

        if log:
            log("encoding the identity layout for comparison (give --identity OUT_IDENTITY to reuse one)")
        return optimize(baked, layout=IDENTITY, progress=False)
    if identity.layout != IDENTITY:
        raise JaxlmError(f"{identity.source}: is layout {identity.layout!r}, not an identity output")
    identity.check_baked(baked)
    return identity


def glb_bytes(baked: Baked, shipped: Optimized, identity: Optimized | None, *,
              include_float: bool = False) -> bytes:
    """The GLB file of `shipped` (made from `baked`) with `identity` beside it (None: none)."""
    check_exportable(baked)
    shipped.check_baked(baked)
    builder = GlbBuilder("jaxlm export")
    groups = add_mesh(builder, baked)
    add_lightmap(builder, baked, shipped, identity, groups, include_float=include_float)
    return builder.glb()


def export(baked: Baked, shipped: Optimized, output: str | os.PathLike, *, identity: Optimized | None = None,
           with_identity: bool = True, include_float: bool = False, validate: str = "auto",
           inputs: tuple = (), log: Callable[[str], None] | None = None) -> ExportResult:
    """Write the GLB of `shipped` (an OUT made from `baked`) to `output`, atomically.

    identity: the identity output to export beside it (None: encode it now, unless
    with_identity is False or shipped is identity). include_float: also the float texels
    (JAXLM_lightmap "float"). validate: "always" (JaxlmError without the validator),
    "auto" (when installed) or "never"; a GLB with validator errors is a JaxlmError and is
    not written. inputs: paths `output` must not overwrite. log: a line per step.
    """
    if validate not in VALIDATE:
        raise JaxlmError(f"validate {validate!r} is not one of {VALIDATE}")
    say = log or (lambda line: None)
    path = check_output(output, inputs=inputs, what="-o")
    check_exportable(baked)
    shipped.check_baked(baked)
    if validate == "always":
        require_validator()   # before any work
    comparison = identity_for(baked, shipped, identity, log) if with_identity else None
    blob = glb_bytes(baked, shipped, comparison, include_float=include_float)
    layouts = (shipped.layout or "unknown",) + ((IDENTITY,) if comparison is not None else ())
    with atomic_path(path) as tmp:
        tmp.write_bytes(blob)
        validation = checked(tmp, validate, say)
    return ExportResult(path, len(blob), layouts, validation)


def checked(path: Path, validate: str, say: Callable[[str], None]) -> Validation | None:
    """Run the validator on the written temporary `path` as `validate` asks (see `export`);
    JaxlmError naming the first errors when it rejects the file. None: not validated."""
    if validate == "never" or (validate == "auto" and find_validator() is None):
        say("glTF validator " + ("skipped (--validate never)" if validate == "never"
                                 else "not installed (scripts/setup.sh): not validated"))
        return None
    validation = validate_glb(path)
    if validation.errors:
        raise JaxlmError(f"the glTF validator rejects the GLB ({validation.errors} errors): "
                         + "; ".join(validation.error_messages[:3]))
    say(f"glTF validator: {validation.errors} errors, {validation.warnings} warnings, {validation.infos} infos")
    return validation


def export_file(baked_path: str | os.PathLike, out_dir: str | os.PathLike, output: str | os.PathLike, *,
                identity_dir: str | os.PathLike | None = None, **options) -> ExportResult:
    """`jaxlm export`: load baked.npz and OUT (and an identity OUT), then `export`."""
    inputs = (baked_path, out_dir) + ((identity_dir,) if identity_dir else ())
    check_output(output, inputs=inputs, what="-o")
    baked = Baked.load(baked_path)
    shipped = Optimized.load(out_dir)
    identity = Optimized.load(identity_dir) if identity_dir else None
    return export(baked, shipped, output, identity=identity, inputs=inputs, **options)
