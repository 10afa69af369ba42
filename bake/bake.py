"""The bake as a pipeline of stages: load -> unwrap -> rasterize -> lighting -> denoise -> result.

Each stage is one library call; `bake_scene` runs them in order (jaxlm.contracts.stages),
reports the plan, the rays traced per effect and one timing line per stage, and returns a
`BakeResult` whose `baked()` is the baked.npz contract (jaxlm.contracts.baked.Baked).

    scene = load_scene("cornell")            # jaxlm.baker.scene: parse, validate, load meshes
    result = bake_scene(scene)               # unwrap (xatlas), raster (+ frames, anti-leak),
                                             # lighting (jaxlm.baker.lighting), denoise (jaxlm.baker.denoise)
    result.baked().save("baked.npz")
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from jaxlm.baker.adaptive import compute_lighting_adaptive
from jaxlm.baker.lighting import Lighting, compute_lighting
from jaxlm.baker.plan import make_plan
from jaxlm.baker.raster import rasterize
from jaxlm.baker.scene import load_scene, with_settings
from jaxlm.baker.trace import Tracer
from jaxlm.baker.types import Samples, Scene
from jaxlm.baker.unwrap import Unwrap, unwrap
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.stages import Stages

__all__ = ["BakeResult", "bake", "bake_scene"]
MIN_COVERAGE = 0.01   # a bake whose samples cover less of the atlas is useless: say so


@dataclass
class BakeResult:
    """Everything baked.npz holds, plus what the bake reports.

    texels: (N, 30) float32 final values (denoised where the plan sampled).
    samples: the N samples (positions, normals, RNM basis, texel_xy, atlas_size).
    lighting: the lighting stage's result (exact and sampled parts, rays, plan).
    mesh: mesh_vertices float32 (V', 3), mesh_faces int32 (F, 3), mesh_uv float32 (V', 2),
        mesh_albedo float32 (F, 3), mesh_light int32 (F,).
    scene_json: the scene as baked; scene_name: the built-in scene's name, "" for a file.
    timings: stage -> wall seconds. rays: effect -> rays.
    trace_seconds: effect -> seconds spent inside embreex, summed over the tracing threads.
    threads: how many tracing threads ran.
    noise: the denoiser's estimated noise per map (jaxlm.baker.denoise.NoiseReport), or None
        when it did not run.
    """

    texels: np.ndarray
    samples: Samples
    lighting: Lighting
    mesh: dict[str, np.ndarray]
    scene_json: str
    scene_name: str
    unwrapped: Unwrap
    timings: dict[str, float] = field(default_factory=dict)
    rays: dict[str, int] = field(default_factory=dict)
    trace_seconds: dict[str, float] = field(default_factory=dict)
    threads: int = 1
    noise: object | None = None

    def baked(self) -> Baked:
        """The baked.npz contract of this bake (validated: finite texels, shapes, dtypes)."""
        s = self.samples
        baked = Baked(texels=np.asarray(self.texels, np.float32), texel_xy=s.texel_xy.astype(np.int32),
                      atlas_size=np.asarray(s.atlas_size, np.int32), position=s.position.astype(np.float32),
                      normal=s.normal.astype(np.float32), basis=s.basis.astype(np.float32),
                      face=s.face.astype(np.int32), chart=np.asarray(s.extra["chart"], np.int32),
                      scene_json=self.scene_json, scene_name=self.scene_name, **self.mesh,
                      noise=None if self.noise is None else self.noise.table(), source="the bake")
        baked.validate()
        return baked


def render_mesh(scene: Scene, unwrapped: Unwrap) -> dict[str, np.ndarray]:
    """The mesh with its lightmap UVs, split at xatlas's seams, for baked.npz."""
    face_light = scene.face_light if scene.face_light is not None else np.full(len(scene.faces), -1)
    return {
        "mesh_vertices": scene.vertices[unwrapped.vmapping].astype(np.float32),
        "mesh_faces": unwrapped.faces.astype(np.int32),
        "mesh_uv": unwrapped.uv.astype(np.float32),
        "mesh_albedo": np.asarray(scene.albedo, dtype=np.float32),
        "mesh_light": np.asarray(face_light, dtype=np.int32),
    }


def _denoise(lighting: Lighting, samples: Samples, enabled: bool, progress: bool,
             noise_target: float | None) -> np.ndarray:
    """The denoise stage: jaxlm.baker.denoise on the sampled part only (a no-op without one),
    keeping maps already at noise_target (None: the denoiser's default)."""
    if not enabled or lighting.stochastic is None:
        return lighting.texels
    from jaxlm.baker.denoise import denoise_lighting  # pyoidn loads only when there is noise

    return denoise_lighting(lighting, samples, enabled=enabled, progress=progress,
                            noise_target=noise_target)


def bake_scene(scene: Scene, *, progress: bool = True, threads: int | None = None,
               log: Callable[[str], None] | None = print,
               on_stage: Callable[[str, float], None] | None = None) -> BakeResult:
    """Run every stage of the bake on a loaded scene (settings from scene.settings).

    threads: tracing threads (default: all cores); the result does not depend on it.
    log: where the plan, rays and stage timings go (None: silent).
    on_stage: called with (stage name, seconds) as each stage ends.
    """
    stages = Stages(log=log, on_stage=on_stage)
    say, stage = stages.say, stages.run
    settings = scene.settings

    say(f"scene: {len(scene.faces):,} triangles, {len(scene.lights)} lights; "
        + (f"resolution {settings.resolution}" if settings.resolution else
           f"{settings.texels_per_unit:g} texels per unit")
        + f", bounces {settings.bounces}, samples {settings.samples}, seed {settings.seed}")
    unwrapped = stage("unwrap", unwrap, scene.vertices, scene.faces, resolution=settings.resolution,
                      texels_per_unit=settings.texels_per_unit)
    w, h = unwrapped.atlas_size
    say(f"unwrap: atlas {w}x{h}, {int(unwrapped.chart.max()) + 1 if len(unwrapped.chart) else 0:,} charts, "
        f"{unwrapped.texels_per_unit:.4g} texels per unit, padding {unwrapped.layout.padding}, "
        f"{'4x4-block aligned' if unwrapped.layout.block_align else 'NOT block aligned (too many charts)'}")
    tracer = stage("bvh", Tracer, scene.vertices, scene.faces, threads=threads)
    samples = stage("raster", rasterize, scene, unwrapped, tracer, progress=progress)
    n = len(samples.face)
    say(f"raster: {n:,} samples ({n / (w * h):.1%} of the atlas), "
        f"{samples.extra['antileak_moved']:,} moved out of geometry")
    if n < MIN_COVERAGE * w * h:
        raise JaxlmError(f"the unwrap covers only {n:,} texels ({n / (w * h):.2%}) of the {w}x{h} atlas: "
                         f"too few to light the scene; try another resolution or texels_per_unit")
    say(f"plan:\n{make_plan(scene)}")
    if settings.noise_target is None:
        lighting = stage("lighting", compute_lighting, scene, samples, progress=progress, tracer=tracer)
    else:                                    # adaptive effort (bake/adaptive.py); prints the spend
        lighting, _ = stage("lighting", compute_lighting_adaptive, scene, samples,
                            noise_target=settings.noise_target, tracer=tracer, progress=progress,
                            log=say)
    texels = stage("denoise", _denoise, lighting, samples, settings.denoise, progress,
                   settings.noise_target)
    if lighting.noise is not None:
        say("noise (relative standard error per map, before -> after denoising):\n"
            + "\n".join(lighting.noise.lines()))
    rays = {"antileak": int(tracer.rays.get("antileak", 0)), **lighting.rays}
    say(lighting.summary())
    say(f"  antileak      {rays['antileak']:>14,} rays")
    timings = stages.seconds
    say("stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items())
        + f"; total {sum(timings.values()):.2f} s")
    return BakeResult(texels=texels, samples=samples, lighting=lighting,
                      mesh=render_mesh(scene, unwrapped), scene_json=scene.source_json,
                      scene_name=scene.name, unwrapped=unwrapped, timings=timings, rays=rays,
                      trace_seconds=dict(tracer.trace_seconds), threads=tracer.threads,
                      noise=lighting.noise)


def bake(scene: Scene | str, *, progress: bool = False, threads: int | None = None,
         log: Callable[[str], None] | None = None, on_stage: Callable[[str, float], None] | None = None,
         **settings) -> Baked:
    """Bake a scene (a loaded Scene, a scene .json or mesh file, or a built-in name such as
    "cornell") into a Baked lightmap. settings override the scene's "bake" section:
    resolution, texels_per_unit, samples, bounces, seed, denoise, noise_target. See
    `bake_scene` for threads, log and on_stage. Raises JaxlmError on a bad scene or option.
    """
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    scene = with_settings(scene, **settings)
    return bake_scene(scene, progress=progress, threads=threads, log=log, on_stage=on_stage).baked()
