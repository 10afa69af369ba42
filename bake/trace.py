"""Ray queries over Embree, threaded, with ray counting.

Closest hits and occlusion go through jaxlm.baker.embree's packets of 8 on one Embree scene (the
library embreex ships; embreex has no packet queries). They trace with the GIL released, so the
bake runs its chunks of work on a thread pool (`Tracer.map`): each worker builds its rays with
numpy or numba (which also release the GIL), traces them and shades them. Bare embreex is
built only for the benchmarks' baseline (`occlusion_rate`).

embreex fixes tnear at 0, so every ray leaves from an origin pushed off its surface by
`Tracer.eps(position)`, a length relative to both the scene's extent and the position's
magnitude (float32 precision falls with |p|), so scenes of 1e-3 m and 1e4 m behave alike.
"""

from __future__ import annotations

import os
import threading
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator, TypeVar

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh
from tqdm import tqdm

from jaxlm.baker.embree import EmbreeScene
from jaxlm.contracts.arrays import unit_or_zero
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.interrupts import check_not_interrupted

# Origin offset = EPS_EXTENT * scene extent + EPS_POSITION * max|p|: about 1 mm in a 100 m level,
# and 64 float32 ulps of the position, far above embree's own hit-point error.
EPS_EXTENT = 1e-5
EPS_POSITION = 4e-6
CHUNK_RAYS = 1 << 16      # rays per chunk of ray arrays (the benchmarks, jaxlm.rendering)
FAR = np.float32(1e37)    # embreex's "no limit" tfar

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True)
class Hits:
    """Closest hits of n rays. t: (n,) float32, inf on a miss. face: (n,) int32, -1 on a miss.
    u, v: (n,) float32 barycentrics of the hit in its triangle (embree's convention:
    p = (1-u-v) v0 + u v1 + v v2)."""

    t: np.ndarray
    face: np.ndarray
    u: np.ndarray
    v: np.ndarray


class Tracer:
    """An embree scene of one triangle soup, plus ray counters per effect.

    vertices: (V, 3) float, faces: (F, 3) int. threads: worker threads for `map`
    (default os.cpu_count()). Queries are thread-safe; counters are kept under a lock.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, *, threads: int | None = None):
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if threads is not None and threads < 1:
            raise JaxlmError(f"threads must be at least 1, got {threads}")
        self.threads = int(threads or os.cpu_count() or 1)
        self.n_faces = len(faces)
        if len(vertices):
            self.bbox = np.stack([vertices.min(axis=0), vertices.max(axis=0)])
        else:
            self.bbox = np.zeros((2, 3))
        diagonal = float(np.linalg.norm(self.bbox[1] - self.bbox[0]))
        self.extent = diagonal if diagonal > 0 else 1.0
        tri = vertices[faces]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        # (F, 3) unit geometric normals, zero for degenerate triangles (which embree never hits).
        self.face_normal = unit_or_zero(cross)
        # a "high" quality BVH: the monastery's direct pass ran 2-3% faster; it builds in ~0.1 s more
        self._packets = EmbreeScene(vertices, faces, quality="high")
        self._vertices, self._faces = vertices, faces    # for the benchmarks' bare embreex
        self._embreex = None
        self._lock = threading.Lock()
        self.rays: dict[str, int] = defaultdict(int)
        self.trace_seconds: dict[str, float] = defaultdict(float)

    @property
    def eps_terms(self) -> tuple[float, float]:
        """(base, per_position): eps(p) = base + per_position · max|p_xyz| (for compiled loops,
        jaxlm.baker.kernels.ray_offset)."""
        return EPS_EXTENT * self.extent, EPS_POSITION

    def eps(self, position: np.ndarray) -> np.ndarray:
        """(n,) float64 origin offsets for (n, 3) positions."""
        a = np.abs(position)
        largest = np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])
        base, per_position = self.eps_terms
        return base + per_position * largest

    def offset(self, position: np.ndarray, side: np.ndarray) -> np.ndarray:
        """Ray origins (n, 3) float32: positions (n, 3) pushed by eps along unit vectors `side`."""
        return (position + self.eps(position)[:, None] * side).astype(np.float32)

    def packet(self):
        """A new jaxlm.baker.embree ray packet of the scene, for a compiled loop on one thread."""
        return self._packets.packet()

    def count(self, effect: str, n: int, seconds: float) -> None:
        """Add n rays of `effect`, traced in `seconds` on one thread, to the counters."""
        with self._lock:
            self.rays[effect] += n
            self.trace_seconds[effect] += seconds

    @staticmethod
    def _tfar(tmax: np.ndarray | None, n: int) -> np.ndarray:
        if tmax is None:
            return np.full(n, FAR)
        return np.ascontiguousarray(np.minimum(tmax, FAR), dtype=np.float32)

    def embreex_scene(self):
        """The same mesh as a bare embreex scene, built on first use (the benchmarks' baseline;
        the bake itself traces only the packet scene)."""
        with self._lock:
            if self._embreex is None:
                scene = rtcs.EmbreeScene()
                if self.n_faces:
                    TriangleMesh(scene, self._vertices.astype(np.float32), self._faces.astype(np.int32))
                # the first run() commits the scene; do it here, before threads share it
                scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), query="OCCLUDED")
                self._embreex = scene
        return self._embreex

    def occluded(self, origins: np.ndarray, directions: np.ndarray, tmax: np.ndarray | None,
                 effect: str) -> np.ndarray:
        """(n,) bool: does anything lie on each ray within (0, tmax)?

        origins: (n, 3) float32; directions: (n, 3) or (1, 3) float32 (one shared direction);
        tmax: (n,) or None (unbounded). Traced on the calling thread in packets of 8
        (jaxlm.baker.embree).
        """
        n = len(origins)
        if n == 0:
            return np.zeros(0, dtype=bool)
        start = time.perf_counter()
        hit = self._packets.occluded(np.ascontiguousarray(origins, dtype=np.float32),
                                     np.ascontiguousarray(directions, dtype=np.float32),
                                     self._tfar(tmax, n))
        self.count(effect, n, time.perf_counter() - start)
        return hit

    def intersect(self, origins: np.ndarray, directions: np.ndarray, tmax: np.ndarray | None,
                  effect: str) -> Hits:
        """Closest hits of n rays within (0, tmax); arguments as in `occluded` (packets of 8)."""
        n = len(origins)
        start = time.perf_counter()
        t, face, u, v = self._packets.intersect(np.ascontiguousarray(origins, dtype=np.float32),
                                                np.ascontiguousarray(directions, dtype=np.float32),
                                                self._tfar(tmax, n))
        if n:
            self.count(effect, n, time.perf_counter() - start)
        return Hits(t, face, u, v)

    def map(self, fn: Callable[[T], R], items: Iterable[T], *, total: int | None = None,
            desc: str = "", progress: bool = True, weight: Callable[[T], int] | None = None,
            unit: str = "chunk", rays: Callable[[], int] | None = None) -> Iterator[R]:
        """fn over items on the thread pool; results in input order, with a progress bar.

        total: the bar's total, in items or (with `weight`, each item's share of it) in `unit`s;
        rays: the rays traced so far, for a rays/s figure on the bar. A stop request
        (jaxlm.contracts.interrupts) is honoured between items: queued items are dropped, the
        running ones (at most `threads`) finish, and KeyboardInterrupt propagates.
        """
        bar = tqdm(total=total, desc=desc, unit=unit, unit_scale=weight is not None,
                   disable=None if progress else True, leave=False)
        start, rays_before = time.perf_counter(), rays() if rays else 0
        pool = ThreadPoolExecutor(self.threads)
        pending = []

        def done():
            future, item = pending.pop(0)
            result = future.result()
            bar.update(weight(item) if weight else 1)
            if rays:
                rate = (rays() - rays_before) / max(time.perf_counter() - start, 1e-9)
                bar.set_postfix_str(f"{rate / 1e6:.2f} Mrays/s", refresh=False)
            return result

        try:
            # Keep at most 2 tasks per thread in flight so results don't pile up in memory.
            for item in items:
                check_not_interrupted()
                pending.append((pool.submit(fn, item), item))
                if len(pending) >= 2 * self.threads:
                    yield done()
            while pending:
                check_not_interrupted()
                yield done()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            bar.close()


def ray_rate(tracer: Tracer, origins: np.ndarray, directions: np.ndarray, tfar: np.ndarray, *,
             packets: bool = False, closest: bool = False) -> float:
    """Rays per second of bare embreex occlusion queries (packets: of jaxlm.baker.embree's packets
    of 8; closest: packet closest-hit queries) on prepared rays: origins, directions (n, 3)
    float32, tfar (n,) float32; in chunks of CHUNK_RAYS over `tracer`'s thread pool size, only
    the tracer running while the clock runs (after one warm-up chunk per thread)."""
    n = len(origins)
    chunks = [(origins[a:a + CHUNK_RAYS], directions[a:a + CHUNK_RAYS], tfar[a:a + CHUNK_RAYS])
              for a in range(0, n, CHUNK_RAYS)]
    scene = None if packets or closest else tracer.embreex_scene()

    def trace(chunk):
        o, d, t = chunk
        if closest:
            return tracer._packets.intersect(o, d, t)
        if packets:
            return tracer._packets.occluded(o, d, t)
        return scene.run(o, d, dists=t.copy(), query="OCCLUDED")

    with ThreadPoolExecutor(tracer.threads) as pool:
        list(pool.map(trace, chunks[: tracer.threads]))   # warm up
        start = time.perf_counter()
        list(pool.map(trace, chunks))
        seconds = time.perf_counter() - start
    return n / seconds


def raw_ray_rate(tracer: Tracer, n: int = 2_000_000, seed: int = 0,
                 position: np.ndarray | None = None, normal: np.ndarray | None = None,
                 packets: bool = False, closest: bool = False, per_origin: int = 1) -> float:
    """Rays per second of bare embreex occlusion queries on `tracer`'s scene and threads: the
    ceiling (packets: of jaxlm.baker.embree's packets of 8 instead; closest: their closest-hit
    queries).

    Random unbounded rays, prepared beforehand so only the tracer runs while the clock runs, in
    chunks of CHUNK_RAYS over the same thread pool size as the bake. Without `position`,
    origins are uniform in the scene's bounding box and directions uniform on the sphere.
    With position, normal (N, 3) (the bake's samples), rays leave random samples (offset by
    eps) in uniform directions of their normal's hemisphere, like the bake's shadow rays;
    per_origin > 1 sends that many consecutive rays from each sample, as the sampled and
    indirect passes trace a texel's samples side by side.
    """
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    if position is None:
        lo, hi = tracer.bbox
        origins = (lo + rng.random((n, 3)) * (hi - lo)).astype(np.float32)
    else:
        pick = np.repeat(rng.integers(0, len(position), -(-n // per_origin)), per_origin)[:n]
        p, nrm = np.asarray(position[pick], np.float64), np.asarray(normal[pick], np.float64)
        flip = np.einsum("nc,nc->n", directions, nrm) < 0
        directions[flip] *= -1
        origins = tracer.offset(p, nrm)
    return ray_rate(tracer, origins, directions.astype(np.float32), np.full(n, FAR),
                    packets=packets, closest=closest)
