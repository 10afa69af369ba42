"""Which lighting effects a scene calls for, and which distinct emitters to trace.

Lights are grouped by geometry: lights of the same type and the same direction / position /
transform (one light in both configs, or the same light listed once per config) form one
`Emitter`, traced once; each config then weighs the shared visibility by its own colour.
A light black in every config is dropped. The lq config costs rays only for its own lights.

Effects:
- "delta": directional and point emitters, one shadow ray per (texel, emitter) pair whose
  light reaches the texel's hemisphere, exact.
- "rect", "sky": sampled emitters, `samples` rays per texel, only when the scene has them.
- "indirect": path tracing `bounces` deep, only when bounces > 0 and some light is on.

Ray-count rule (the tests check it). Delta: for each texel and delta emitter, exactly one
shadow ray when the light is above the texel's true-normal hemisphere (n·l > 0) and, for a
point light, farther than the ray offset eps; otherwise the pair is culled (it receives
nothing: b_k integrates over that hemisphere only). So rays["delta"] + culled["delta"] =
texels × delta emitters, and rays["delta"] = texels × delta emitters when every texel faces
every light. Sampled effects trace one ray per (texel, sample) whose unshadowed contribution
is nonzero (direction in the hemisphere; for rect, a sample on the emitting side).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jaxlm.baker.types import Light, Scene
from jaxlm.contracts.channels import CONFIGS

DELTA_TYPES = ("directional", "point")
SAMPLED_TYPES = ("rect", "sky")


@dataclass(frozen=True)
class Emitter:
    """One distinct light geometry. colors: (len(CONFIGS), 3) float64, the summed colour of
    its lights per config (zero where absent). sources: indices into scene.lights."""

    type: str
    colors: np.ndarray
    sources: tuple[int, ...]
    direction: np.ndarray | None = None
    position: np.ndarray | None = None
    transform: np.ndarray | None = None

    @property
    def is_delta(self) -> bool:
        return self.type in DELTA_TYPES

    @property
    def configs(self) -> tuple[str, ...]:
        return tuple(c for c, rgb in zip(CONFIGS, self.colors) if np.any(rgb > 0))

    def describe(self) -> str:
        """A short description of where the emitter is."""
        if self.type == "directional":
            return "dir " + _vec(self.direction)
        if self.type == "point":
            return "at " + _vec(self.position)
        if self.type == "rect":
            return "centre " + _vec(self.transform[:3, 3])
        return "environment"


def _vec(x: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.3g}" for v in x) + ")"


def _geometry_key(light: Light) -> tuple:
    """Lights with equal keys cast the same shadows."""
    if light.type == "directional":
        d = np.asarray(light.direction, dtype=np.float64)
        return (light.type, (d / np.linalg.norm(d)).tobytes())
    if light.type == "point":
        return (light.type, np.asarray(light.position, dtype=np.float64).tobytes())
    if light.type == "rect":
        return (light.type, np.asarray(light.transform, dtype=np.float64).tobytes())
    return (light.type,)


@dataclass(frozen=True)
class Plan:
    """What `compute_lighting` runs. emitters: the distinct non-black emitters, delta first."""

    emitters: tuple[Emitter, ...]
    bounces: int
    samples: int
    seed: int
    dropped: tuple[int, ...] = ()    # indices of lights black in every config

    @property
    def delta(self) -> tuple[Emitter, ...]:
        return tuple(e for e in self.emitters if e.is_delta)

    @property
    def sampled(self) -> tuple[Emitter, ...]:
        return tuple(e for e in self.emitters if not e.is_delta)

    @property
    def rects(self) -> tuple[Emitter, ...]:
        return tuple(e for e in self.emitters if e.type == "rect")

    @property
    def sky(self) -> Emitter | None:
        return next((e for e in self.emitters if e.type == "sky"), None)

    @property
    def effects(self) -> tuple[str, ...]:
        """The effects that run, in order."""
        out = []
        if self.delta:
            out.append("delta")
        if self.rects:
            out.append("rect")
        if self.sky is not None:
            out.append("sky")
        if self.indirect:
            out.append("indirect")
        return tuple(out)

    @property
    def indirect(self) -> bool:
        return self.bounces > 0 and bool(self.emitters)

    @property
    def stochastic(self) -> bool:
        """Does any sampled (noisy) effect run?"""
        return bool(self.sampled) or self.indirect

    def __str__(self) -> str:
        lines = [f"lighting plan: effects {', '.join(self.effects) or 'none (no lights)'}; "
                 f"bounces {self.bounces}; samples/texel {self.samples if self.stochastic else '-'}"
                 f"; seed {self.seed}"]
        lines.append(f"  {'emitter':<12}{'configs':<9}{'effect':<10}{'lights':<8}where")
        for e in self.emitters:
            effect = "delta" if e.is_delta else e.type
            lines.append(f"  {e.type:<12}{'+'.join(e.configs):<9}{effect:<10}"
                         f"{','.join(map(str, e.sources)):<8}{e.describe()}")
        if self.dropped:
            lines.append(f"  dropped (black in every config): lights {list(self.dropped)}")
        return "\n".join(lines)


def make_plan(scene: Scene) -> Plan:
    """The plan for `scene`: distinct emitters (shared across configs) and the effects to run."""
    groups: dict[tuple, list[int]] = {}
    for i, light in enumerate(scene.lights):
        groups.setdefault(_geometry_key(light), []).append(i)
    emitters, dropped = [], []
    for indices in groups.values():
        colors = np.zeros((len(CONFIGS), 3))
        for i in indices:
            for config in scene.lights[i].configs:
                colors[CONFIGS.index(config)] += np.asarray(scene.lights[i].color, np.float64)
        if not np.any(colors > 0):
            dropped.extend(indices)
            continue
        first = scene.lights[indices[0]]
        direction = None
        if first.direction is not None:
            direction = np.asarray(first.direction, np.float64)
            direction = direction / np.linalg.norm(direction)
        emitters.append(Emitter(
            type=first.type, colors=colors, sources=tuple(indices), direction=direction,
            position=None if first.position is None else np.asarray(first.position, np.float64),
            transform=None if first.transform is None else np.asarray(first.transform, np.float64)))
    emitters.sort(key=lambda e: (not e.is_delta, e.type != "rect"))   # delta, rect, sky
    s = scene.settings
    return Plan(emitters=tuple(emitters), bounces=int(s.bounces), samples=int(s.samples),
                seed=int(s.seed), dropped=tuple(sorted(dropped)))
