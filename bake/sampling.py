"""Seeded, counter-based random numbers and the direction / light sampling of the bake.

Every random number is a hash of (seed, stream, index, dimension), so a texel's samples depend
on nothing else: not on the chunking, not on the thread count, not on other texels. The
per-texel sample sets are a rank-1 lattice (the R_d sequence, low discrepancy for any count)
with a random shift per texel (Cranley-Patterson rotation).
"""

from __future__ import annotations

import zlib

import numpy as np

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MASK = (1 << 64) - 1


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser on uint64 arrays (wrapping arithmetic)."""
    x = (x ^ (x >> np.uint64(30))) * _M1
    x = (x ^ (x >> np.uint64(27))) * _M2
    return x ^ (x >> np.uint64(31))


def _key(seed: int, stream: str) -> np.uint64:
    return np.uint64((int(seed) * 0x9E3779B97F4A7C15 + zlib.crc32(stream.encode())) & _MASK)


def uniforms(seed: int, stream: str, index: np.ndarray, dims: int) -> np.ndarray:
    """(n, dims) float64 in [0, 1), a pure function of (seed, stream, index[i], dimension)."""
    with np.errstate(over="ignore"):
        h = _mix(np.asarray(index, dtype=np.uint64) * _GOLDEN ^ _key(seed, stream))
        d = np.arange(1, dims + 1, dtype=np.uint64) * _GOLDEN
        bits = _mix(h[:, None] + d[None, :])
    return (bits >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def kronecker_steps(dims: int) -> np.ndarray:
    """(dims,) the R_d sequence's steps 1/φ_d^j, φ_d the root > 1 of x^(d+1) = x + 1
    (Roberts 2018; d = 2 is the plastic number): low discrepancy in every dimension count."""
    phi = 2.0
    for _ in range(64):                       # fixed-point iteration, converges fast
        phi = (1.0 + phi) ** (1.0 / (dims + 1))
    return 1.0 / phi ** np.arange(1, dims + 1)


def round_seed(seed: int, round_: int) -> int:
    """An independent seed per round: rounds are independent randomised-QMC replicates, which
    is what makes the spread of their means a valid error estimate."""
    return int(np.random.SeedSequence([int(seed), int(round_)]).generate_state(1)[0] >> 1)


def stratified(seed: int, stream: str, texel: np.ndarray, samples: int,
               dims: int = 2) -> np.ndarray:
    """(m, samples, dims) float64 in [0, 1): the R_d lattice shifted at random per texel."""
    lattice = (0.5 + np.arange(samples)[:, None] * kronecker_steps(dims)[None, :]) % 1.0
    shift = uniforms(seed, stream, texel, dims)
    return (lattice[None, :, :] + shift[:, None, :]) % 1.0


def padded(seed: int, stream: str, texel: np.ndarray, samples: int, pairs: int) -> np.ndarray:
    """(m, samples, 2·pairs) float64: `pairs` independent stratified 2D sets per texel, each in
    its own random sample order (padding, as pbrt does), so that no pair correlates with
    another through the lattice index."""
    m = len(texel)
    index = np.asarray(texel, np.int64)[:, None] * samples + np.arange(samples)[None, :]
    out = []
    for j in range(pairs):
        points = stratified(seed, f"{stream}.{j}", texel, samples)
        order = np.argsort(uniforms(seed, f"{stream}.{j}.order", index.reshape(-1), 1)
                           .reshape(m, samples), axis=1, kind="stable")
        out.append(np.take_along_axis(points, order[..., None], axis=1))
    return np.concatenate(out, axis=-1) if out else np.zeros((m, samples, 0))


def orthonormal(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (..., 3) completing unit vectors z (..., 3) to a frame (Duff et al.)."""
    sign = np.where(z[..., 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + z[..., 2])
    b = z[..., 0] * z[..., 1] * a
    t1 = np.stack([1.0 + sign * z[..., 0] ** 2 * a, sign * b, -sign * z[..., 0]], axis=-1)
    t2 = np.stack([b, sign + z[..., 1] ** 2 * a, -z[..., 1]], axis=-1)
    return t1, t2


def cosine_around(z: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Cosine-weighted unit directions (..., 3) about unit axes z (..., 3); u (..., 2) in [0,1)."""
    r = np.sqrt(u[..., 0])
    phi = 2.0 * np.pi * u[..., 1]
    cz = np.sqrt(np.maximum(0.0, 1.0 - u[..., 0]))
    t1, t2 = orthonormal(z)
    return ((r * np.cos(phi))[..., None] * t1 + (r * np.sin(phi))[..., None] * t2
            + cz[..., None] * z)


def basis_lobes(basis: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample the mixture of the three cosine lobes about the RNM normals b_k.

    basis: (m, 3, 3) unit b_k; u: (m, S, 2). Returns omega (m, S, 3) unit directions,
    cos_b (m, S, 3) = b_k·omega, and pdf (m, S) = Σ_k max(0, b_k·omega) / (3π) per steradian.
    The estimator weight max(0, b_k·ω)/pdf is at most 3π, and since Σ_k b_k = √3 n for an RNM
    basis, n·ω/pdf ≤ √3 π too: bounded, unlike cosine sampling about n alone.
    """
    lobe = np.minimum((3.0 * u[..., 0]).astype(np.int64), 2)            # (m, S)
    rescaled = np.stack([3.0 * u[..., 0] - lobe, u[..., 1]], axis=-1)
    axis = np.take_along_axis(basis, lobe[..., None], axis=1)              # (m, S, 3)
    omega = cosine_around(axis, rescaled)
    cos_b = np.einsum("msc,mkc->msk", omega, basis)
    pdf = np.maximum(cos_b, 0.0).sum(axis=-1) / (3.0 * np.pi)
    return omega, cos_b, pdf


def lobe_integrals(basis: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(m, 3) exact ∫_{n·ω>0} max(0, b_k·ω) dω = π (1 + b_k·n) / 2 (the tilted-plane sky view
    factor) for basis (m, 3, 3) and normal (m, 3)."""
    c = np.clip(np.einsum("mkc,mc->mk", basis, normal), -1.0, 1.0)
    return 0.5 * np.pi * (1.0 + c)


class RectFrame:
    """A rect light: the world image of [-1,1]² of its local z=0 plane, emitting toward
    normal = T e_x × T e_y (local +z for a rotation).

    centre, ax, ay: (3,) float64 (point = centre + s ax + t ay, s, t in [-1,1]);
    normal: (3,) unit, on the emitting side; area: float; corners: (4, 3).
    """

    def __init__(self, transform: np.ndarray):
        t = np.asarray(transform, dtype=np.float64)
        linear = t[:3, :3]
        self.centre = t[:3, 3].copy()
        self.ax, self.ay = linear[:, 0].copy(), linear[:, 1].copy()
        cross = np.cross(self.ax, self.ay)
        self.area = 4.0 * float(np.linalg.norm(cross))
        # The scene format's emission normal (jaxlm.baker.scene): T e_x × T e_y, local +z for a
        # rotation, for any T (a mirroring T does not flip it; the mesh quad faces it too).
        self.normal = cross / max(float(np.linalg.norm(cross)), 1e-300)
        self.corners = np.array([self.centre + s * self.ax + r * self.ay
                                 for s in (-1, 1) for r in (-1, 1)])

    def points(self, u: np.ndarray) -> np.ndarray:
        """(..., 3) points uniform on the rect for u (..., 2) in [0, 1)."""
        return (self.centre + (2 * u[..., :1] - 1) * self.ax + (2 * u[..., 1:2] - 1) * self.ay)

    def may_reach(self, position: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """(m,) bool: can the rect light any part of the hemisphere of (position, normal)?
        False when the texel is behind the emitting side or the rect lies below its horizon."""
        front = (position - self.centre) @ self.normal > 0
        above = np.einsum("mc,jmc->jm", normal, self.corners[:, None, :] - position[None]) > 0
        return front & above.any(axis=0) & (self.area > 0)

    def sample(self, position: np.ndarray, normal: np.ndarray, u: np.ndarray, eps: np.ndarray):
        """One area sample per point toward the rect.

        position, normal: (n, 3); u: (n, 2); eps: (n,) ray offsets. Returns omega (n, 3) unit
        toward the sample, tmax (n,) shadow ray length, geometry (n,) = cos_L · area / r² (the
        solid-angle weight of the sample, per unit radiance), cos_n (n,) = n·omega, and
        valid (n,) bool: the sample faces the point, lies above its horizon, and r > 2 eps.
        """
        v = self.points(u) - position
        r = np.sqrt(np.einsum("nc,nc->n", v, v))
        ok = r > 2 * eps
        omega = v / np.where(ok, r, 1.0)[:, None]
        cos_l = -(omega @ self.normal)
        cos_n = np.einsum("nc,nc->n", omega, normal)
        valid = ok & (cos_l > 0) & (cos_n > 0)
        geometry = np.where(valid, cos_l * self.area / np.where(ok, r * r, 1.0), 0.0)
        return omega, r - 2 * eps, geometry, cos_n, valid
