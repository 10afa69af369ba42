"""Seeded, counter-based random numbers and the direction / light sampling of the bake, as scalar
functions for the compiled passes (numba, inlined into jaxlm.baker.paths).

Every random number is a hash of (seed, stream, index, dimension): `stream_key(seed, stream)`
in Python, then `uniform(key, index, dim)` in the loops, so a texel's samples depend on nothing
else: not on the chunking, not on the thread count, not on other texels. The per-texel sample
sets are a rank-1 lattice (the R_d sequence, low discrepancy for any count, `lattice`) with a
random shift per texel (Cranley-Patterson rotation, `texel_shift`, `lattice_point`).
"""

from __future__ import annotations

import functools
import math
import zlib

import numba
import numpy as np

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MASK = (1 << 64) - 1
_TO_UNIT = 1.0 / (1 << 53)


def stream_key(seed: int, stream: str) -> np.uint64:
    """The hash key of one random stream (a name such as "sky") of one seed."""
    return np.uint64((int(seed) * 0x9E3779B97F4A7C15 + zlib.crc32(stream.encode())) & _MASK)


@numba.njit(nogil=True, cache=True, inline="always")
def _mix(x):
    """splitmix64's finaliser on a uint64 (wrapping arithmetic)."""
    x = (x ^ (x >> np.uint64(30))) * _M1
    x = (x ^ (x >> np.uint64(27))) * _M2
    return x ^ (x >> np.uint64(31))


@numba.njit(nogil=True, cache=True, inline="always")
def uniform(key, index, dim):
    """A float64 in [0, 1): a pure function of (stream key, index >= 0, dimension >= 0)."""
    h = _mix((np.uint64(index) * _GOLDEN) ^ key)
    bits = _mix(h + np.uint64(dim + 1) * _GOLDEN)
    return np.float64(bits >> np.uint64(11)) * _TO_UNIT


def kronecker_steps(dims: int) -> np.ndarray:
    """(dims,) the R_d sequence's steps 1/φ_d^j, φ_d the root > 1 of x^(d+1) = x + 1
    (Roberts 2018; d = 2 is the plastic number): low discrepancy in every dimension count."""
    phi = 2.0
    for _ in range(64):                       # fixed-point iteration, converges fast
        phi = (1.0 + phi) ** (1.0 / (dims + 1))
    return 1.0 / phi ** np.arange(1, dims + 1)


@functools.lru_cache(maxsize=64)
def lattice(samples: int) -> np.ndarray:
    """(samples, 2) float64 in [0, 1), read-only: the 2D R_2 lattice, the same for every texel
    (cached: the passes ask for it once per chunk and round)."""
    points = (0.5 + np.arange(samples)[:, None] * kronecker_steps(2)[None, :]) % 1.0
    points.flags.writeable = False
    return points


@numba.njit(nogil=True, cache=True, inline="always")
def texel_shift(key, texel):
    """(s0, s1): the random shift of `texel`'s lattice in stream `key` (dimensions 0 and 1)."""
    return uniform(key, texel, 0), uniform(key, texel, 1)


@numba.njit(nogil=True, cache=True, inline="always")
def lattice_point(points, s, shift0, shift1):
    """(u0, u1): lattice point s of `points` (S, 2) moved by a texel's shift (`texel_shift`),
    modulo 1. Both terms lie in [0, 1), so the sum is below 2 and v - 1 is exact: the same
    value as `% 1.0`, without a call to fmod."""
    u0, u1 = points[s, 0] + shift0, points[s, 1] + shift1
    return u0 - 1.0 if u0 >= 1.0 else u0, u1 - 1.0 if u1 >= 1.0 else u1


def round_seed(seed: int, round_: int) -> int:
    """An independent seed per round: rounds are independent randomised-QMC replicates, which
    is what makes the spread of their means a valid error estimate."""
    return int(np.random.SeedSequence([int(seed), int(round_)]).generate_state(1)[0] >> 1)


@numba.njit(nogil=True, cache=True, inline="always")
def cosine_around(zx, zy, zz, u0, u1):
    """A cosine-weighted unit direction about the unit axis z for (u0, u1) in [0, 1)², in a
    tangent frame completing z (Duff et al.)."""
    sign = 1.0 if zz >= 0.0 else -1.0
    a = -1.0 / (sign + zz)
    b = zx * zy * a
    t1x, t1y, t1z = 1.0 + sign * zx * zx * a, sign * b, -sign * zx
    t2x, t2y, t2z = b, sign + zy * zy * a, -zy
    r = math.sqrt(u0)
    phi = 2.0 * math.pi * u1
    c, s = r * math.cos(phi), r * math.sin(phi)
    cz = math.sqrt(max(0.0, 1.0 - u0))
    return c * t1x + s * t2x + cz * zx, c * t1y + s * t2y + cz * zy, c * t1z + s * t2z + cz * zz


@numba.njit(nogil=True, cache=True, inline="always")
def basis_lobes(basis, i, u0, u1):
    """Sample the mixture of the three cosine lobes about the RNM normals b_k = basis[i, k].

    Returns (ox, oy, oz, cos_b0, cos_b1, cos_b2, pdf): a unit direction, b_k·ω and
    pdf = Σ_k max(0, b_k·ω) / (3π) per steradian. The estimator weight max(0, b_k·ω)/pdf is
    at most 3π, and since Σ_k b_k = √3 n for an RNM basis, n·ω/pdf ≤ √3 π too: bounded,
    unlike cosine sampling about n alone.
    """
    lobe = min(int(3.0 * u0), 2)
    ox, oy, oz = cosine_around(basis[i, lobe, 0], basis[i, lobe, 1], basis[i, lobe, 2],
                               3.0 * u0 - lobe, u1)
    c0 = ox * basis[i, 0, 0] + oy * basis[i, 0, 1] + oz * basis[i, 0, 2]
    c1 = ox * basis[i, 1, 0] + oy * basis[i, 1, 1] + oz * basis[i, 1, 2]
    c2 = ox * basis[i, 2, 0] + oy * basis[i, 2, 1] + oz * basis[i, 2, 2]
    return ox, oy, oz, c0, c1, c2, (max(c0, 0.0) + max(c1, 0.0) + max(c2, 0.0)) / (3.0 * math.pi)


@numba.njit(nogil=True, cache=True, inline="always")
def lobe_integral(basis, i, k, nx, ny, nz):
    """The exact ∫_{n·ω>0} max(0, b_k·ω) dω = π (1 + b_k·n) / 2 (the tilted-plane sky view
    factor) of b_k = basis[i, k]."""
    c = basis[i, k, 0] * nx + basis[i, k, 1] * ny + basis[i, k, 2] * nz
    return 0.5 * math.pi * (1.0 + min(max(c, -1.0), 1.0))


# A rect light as the compiled loops take it: one float64 row of RECT_FLOATS,
# centre xyz, ax xyz, ay xyz, emitting normal xyz, area (point = centre + s ax + t ay, s, t in [-1, 1]).
RECT_FLOATS = 13


def rect_row(transform: np.ndarray) -> np.ndarray:
    """(RECT_FLOATS,) float64 of the rect light that maps [-1,1]² of its local z=0 plane by the
    4x4 `transform`, emitting toward T e_x × T e_y (the scene format's emission normal: local +z
    for a rotation; a mirroring T does not flip it, the mesh quad faces it too)."""
    t = np.asarray(transform, dtype=np.float64)
    ax, ay = t[:3, 0], t[:3, 1]
    cross = np.cross(ax, ay)
    length = float(np.linalg.norm(cross))
    return np.concatenate([t[:3, 3], ax, ay, cross / max(length, 1e-300), [4.0 * length]])


@numba.njit(nogil=True, cache=True, inline="always")
def rect_reaches(rect, x, y, z, nx, ny, nz):
    """Can the rect light any part of the hemisphere of point (x, y, z) with normal n? False
    when the point is behind the emitting side or the rect lies below its horizon."""
    if (x - rect[0]) * rect[9] + (y - rect[1]) * rect[10] + (z - rect[2]) * rect[11] <= 0.0:
        return False
    if rect[12] <= 0.0:
        return False
    for s in (-1.0, 1.0):
        for t in (-1.0, 1.0):
            cx = rect[0] + s * rect[3] + t * rect[6]
            cy = rect[1] + s * rect[4] + t * rect[7]
            cz = rect[2] + s * rect[5] + t * rect[8]
            if nx * (cx - x) + ny * (cy - y) + nz * (cz - z) > 0.0:
                return True
    return False


@numba.njit(nogil=True, cache=True, inline="always", error_model="numpy")
def rect_sample(rect, x, y, z, nx, ny, nz, u0, u1, e):
    """One area sample of the rect toward point (x, y, z) with normal n, ray offset e.

    Returns (valid, ox, oy, oz, tmax, geometry, cos_n): the unit direction toward the sample,
    the shadow ray's length r - 2e, geometry = cos_L · area / r² (the solid-angle weight per
    unit radiance) and cos_n = n·ω; valid: the sample faces the point, lies above its horizon
    and r > 2e (geometry is 0 otherwise).
    """
    a, b = 2.0 * u0 - 1.0, 2.0 * u1 - 1.0
    vx = rect[0] + a * rect[3] + b * rect[6] - x
    vy = rect[1] + a * rect[4] + b * rect[7] - y
    vz = rect[2] + a * rect[5] + b * rect[8] - z
    r = math.sqrt(vx * vx + vy * vy + vz * vz)
    if not r > 2.0 * e:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    ox, oy, oz = vx / r, vy / r, vz / r
    cos_l = -(ox * rect[9] + oy * rect[10] + oz * rect[11])
    cos_n = ox * nx + oy * ny + oz * nz
    if not (cos_l > 0.0 and cos_n > 0.0):
        return False, ox, oy, oz, r - 2.0 * e, 0.0, cos_n
    return True, ox, oy, oz, r - 2.0 * e, cos_l * rect[12] / (r * r), cos_n
