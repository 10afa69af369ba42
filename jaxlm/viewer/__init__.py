"""`jaxlm view`: a self-contained WebGL2 viewer of a jaxlm output (docs/export.md).

DIR/ holds index.html (page, script and the shipped jaxlm/runtime/lightmap.glsl inlined),
level.glb (jaxlm export's GLB with the float texels), fallback.bin (the maps decoded to half
floats, for browsers without EXT_texture_compression_bptc) and data.js (the same two files
as base64, read when the page is opened from file://, where fetch is refused). No network.
"""

from __future__ import annotations

import base64
import html
import json
import os
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Callable

import numpy as np

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS, TEXTURES
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_dir, check_output
from jaxlm.contracts.optimized import Optimized
from jaxlm.exporting import export, identity_for
from jaxlm.exporting.scene import check_exportable
from jaxlm.rendering import BACKGROUND, Camera, default_camera, render_all
from jaxlm.rendering.sampling import runtime_shader

__all__ = ["DIFFERENCE_GAIN", "KIND", "ViewResult", "page", "view", "view_file", "viewer_meta"]

KIND = "view"            # the OUTPUT_MARK kind of a viewer folder
GLB, FALLBACK, DATA_SCRIPT = "level.glb", "fallback.bin", "data.js"
DIFFERENCE_GAIN = 8.0    # the difference view shows |optimized - float| this much brighter


@dataclass(frozen=True)
class ViewResult:
    """What view wrote: the folder, the camera the page opens with and its exposure per config."""

    path: Path
    camera: Camera
    exposure: dict[str, float]


def exposures(baked: Baked, camera: Camera, size: tuple[int, int]) -> dict[str, float]:
    """Per config the exposure `jaxlm render` uses at this camera and size (the float
    original's, jaxlm.rendering.auto_exposure): the viewer's tone map matches it."""
    return {c: float(render_all(baked, camera=camera, size=size, config=c).exposure) for c in CONFIGS}


def fallback_planes(layouts: dict[str, Optimized]) -> tuple[bytes, dict]:
    """The maps of each layout (role -> Optimized) decoded (imagecodecs) to float16 planes
    (H', W', 3): the bytes and, per role and texture, (byte offset, value count)."""
    chunks, index, offset = [], {}, 0
    for role, optimized in layouts.items():
        index[role] = {}
        for name in TEXTURES:
            half = optimized.decode(name).astype("<f2").tobytes()
            index[role][name] = (offset, len(half) // 2)
            chunks.append(half)
            offset += len(half)
    return b"".join(chunks), index


def viewer_meta(baked: Baked, camera: Camera, exposure: dict[str, float], fallback_index: dict) -> dict:
    """The page's settings (#jaxlm-meta): files, camera, exposure, scene size."""
    vertices = np.asarray(baked.mesh_vertices, np.float64)
    radius = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))) / 2
    return {"glb": GLB, "dataScript": DATA_SCRIPT, "fallback": {"file": FALLBACK, "planes": fallback_index},
            "camera": {"eye": list(camera.eye), "target": list(camera.target), "up": list(camera.up),
                       "fov": camera.fov_deg},
            "exposure": exposure, "differenceGain": DIFFERENCE_GAIN, "background": BACKGROUND.tolist(),
            "sceneRadius": max(radius, 1e-6), "texels": len(baked)}


def page(meta: dict, size: tuple[int, int], title: str) -> str:
    """index.html: the template with its styles, script, settings and the shipped GLSL inlined."""
    static = files("jaxlm.viewer").joinpath("static")
    text = static.joinpath("index.html").read_text(encoding="utf-8")
    # Inside <script> elements only "</" could end them early.
    meta_json = json.dumps(meta).replace("</", "<\\/")
    glsl = runtime_shader("glsl")
    if "</" in glsl:
        raise JaxlmError("jaxlm/runtime/lightmap.glsl contains '</', which would end the page's script element")
    for key, value in (("CSS", static.joinpath("viewer.css").read_text(encoding="utf-8")),
                       ("SCRIPT", static.joinpath("viewer.js").read_text(encoding="utf-8")),
                       ("META", meta_json), ("LIGHTMAP_GLSL", glsl), ("TITLE", html.escape(title)),
                       ("WIDTH", str(size[0])), ("HEIGHT", str(size[1]))):
        text = text.replace("{{" + key + "}}", value)
    return text


def data_script(named: dict[str, bytes]) -> str:
    """data.js: window.JAXLM_FILES = {name: base64 of the file's bytes}."""
    encoded = {name: base64.b64encode(blob).decode("ascii") for name, blob in named.items()}
    return "window.JAXLM_FILES = " + json.dumps(encoded) + ";\n"


def view(baked: Baked, shipped: Optimized, out_dir: str | os.PathLike, *, identity: Optimized | None = None,
         with_identity: bool = True, size: tuple[int, int] = (512, 512), camera: Camera | None = None,
         force: bool = False, validate: str = "auto", inputs: tuple = (),
         log: Callable[[str], None] | None = None) -> ViewResult:
    """Write the viewer of `shipped` (an OUT made from `baked`) into the folder `out_dir`,
    atomically. size (W, H): the canvas, and the image size whose exposure the page uses;
    camera: where it opens (default: `jaxlm render`'s). identity / with_identity / validate / log as in
    jaxlm.exporting.export; force: replace a folder that is not an earlier viewer."""
    if not (1 <= size[0] <= 8192 and 1 <= size[1] <= 8192):
        raise JaxlmError(f"viewer size {size[0]}x{size[1]}: each side must lie in 1..8192")
    check_output(out_dir, inputs=inputs, kind=KIND, force=force, what="-o")
    check_exportable(baked)
    shipped.check_baked(baked)
    comparison = identity_for(baked, shipped, identity, log) if with_identity else None
    camera = camera or default_camera(baked, size)
    exposure = exposures(baked, camera, size)
    layouts = {"shipped": shipped, **({"identity": comparison} if comparison is not None else {})}
    fallback, fallback_index = fallback_planes(layouts)
    title = baked.scene_name or Path(str(baked.source)).stem
    with atomic_dir(out_dir, KIND) as tmp:
        export(baked, shipped, tmp / GLB, identity=comparison, with_identity=comparison is not None,
               include_float=True, validate=validate, log=log)
        (tmp / FALLBACK).write_bytes(fallback)
        (tmp / DATA_SCRIPT).write_text(data_script({GLB: (tmp / GLB).read_bytes(), FALLBACK: fallback}))
        (tmp / "index.html").write_text(page(viewer_meta(baked, camera, exposure, fallback_index), size, title),
                                        encoding="utf-8")
    return ViewResult(Path(out_dir), camera, exposure)


def view_file(baked_path: str | os.PathLike, out_dir: str | os.PathLike, output: str | os.PathLike, *,
              identity_dir: str | os.PathLike | None = None, **options) -> ViewResult:
    """`jaxlm view`: load baked.npz and OUT (and an identity OUT), then `view`."""
    inputs = (baked_path, out_dir) + ((identity_dir,) if identity_dir else ())
    check_output(output, inputs=inputs, kind=KIND, force=options.get("force", False), what="-o")
    baked = Baked.load(baked_path)
    shipped = Optimized.load(out_dir)
    identity = Optimized.load(identity_dir) if identity_dir else None
    return view(baked, shipped, output, identity=identity, inputs=inputs, **options)
