"""jaxlm.baker.trace: embreex queries, origin offsets, ray counts, threads."""

import numpy as np

from jaxlm.baker.trace import Tracer, raw_ray_rate
from lighting_scenes import box, merge, quad


def _tracer(threads=None):
    v, f = merge(quad(), box((-0.25, -0.25, 0.5), (0.25, 0.25, 0.75)))
    return Tracer(v, f, threads=threads)


def test_occluded_respects_tmax_and_shared_direction():
    tracer = _tracer()
    origins = np.array([[0.5, 0.5, 1.0], [0.5, 0.5, 1.0], [0.0, 0.0, 1.0], [5.0, 5.0, 1.0]],
                       np.float32)
    down = np.array([[0.0, 0.0, -1.0]], np.float32)
    hit = tracer.occluded(origins, down, np.array([2.0, 0.5, 2.0, 2.0]), "test")
    assert hit.tolist() == [True, False, True, False]
    unbounded = tracer.occluded(origins, np.repeat(down, 4, axis=0), None, "test")
    assert unbounded.tolist() == [True, True, True, False]
    assert tracer.rays["test"] == 8


def test_intersect_returns_distance_face_and_barycentrics():
    tracer = _tracer()
    origins = np.array([[0.5, 0.5, 0.25], [0.0, 0.0, 0.25], [3.0, 0.0, 0.25]], np.float32)
    up = np.array([[0.0, 0.0, 1.0]], np.float32)
    down = np.array([[0.0, 0.0, -1.0]], np.float32)
    h = tracer.intersect(origins, np.concatenate([down, up, up]), None, "test")
    assert np.allclose(h.t[:2], [0.25, 0.25]) and np.isinf(h.t[2])
    assert h.face[2] == -1 and h.face[0] in (0, 1) and h.face[1] >= 2
    v, f = merge(quad(), box((-0.25, -0.25, 0.5), (0.25, 0.25, 0.75)))
    tri = v[f[h.face[0]]]
    p = (1 - h.u[0] - h.v[0]) * tri[0] + h.u[0] * tri[1] + h.v[0] * tri[2]
    assert np.allclose(p, [0.5, 0.5, 0.0], atol=1e-6)
    assert tracer.face_normal[h.face[0]] @ [0, 0, 1] > 0.999


def test_eps_scales_with_extent_and_position():
    v, f = quad()
    small, big = Tracer(v * 1e-3, f), Tracer(v * 1e4, f)
    p = np.array([[0.5, 0.5, 0.0]])
    assert np.isclose(big.eps(p * 1e4)[0] / small.eps(p * 1e-3)[0], 1e7)
    far = np.array([[1e4, 0.0, 0.0]])
    # 64 float32 ulps at |p| = 1e4 is ~0.06; the offset must exceed the position's precision.
    assert big.eps(far)[0] > 64 * np.spacing(np.float32(1e4))


def test_results_do_not_depend_on_threads_and_map_keeps_order():
    rng = np.random.default_rng(1)
    origins = rng.uniform(-1, 1, (5000, 3)).astype(np.float32)
    dirs = rng.normal(size=(5000, 3)).astype(np.float32)
    results = []
    for threads in (1, 2, 3):
        tracer = _tracer(threads)
        chunks = [(a, a + 700) for a in range(0, 5000, 700)]
        parts = tracer.map(lambda ab: tracer.occluded(origins[ab[0]:ab[1]], dirs[ab[0]:ab[1]],
                                                      None, "x"), chunks, progress=False)
        results.append(np.concatenate(list(parts)))
        assert tracer.rays["x"] == 5000
    assert all((r == results[0]).all() for r in results)
    assert 0 < results[0].mean() < 1


def test_empty_scene_hits_nothing():
    tracer = Tracer(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    o = np.zeros((3, 3), np.float32)
    assert not tracer.occluded(o, np.ones((1, 3), np.float32), None, "x").any()
    assert (tracer.intersect(o, np.ones((1, 3), np.float32), None, "x").face == -1).all()


def test_raw_ray_rate_is_a_positive_rate():
    tracer = _tracer()
    rate = raw_ray_rate(tracer, n=100_000)
    position = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0]])
    normal = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    surface = raw_ray_rate(tracer, n=100_000, position=position, normal=normal)
    grouped = raw_ray_rate(tracer, n=100_000, position=position, normal=normal, closest=True,
                           per_origin=64)
    assert np.isfinite(rate) and rate > 1e4 and np.isfinite(surface) and surface > 1e4
    assert np.isfinite(grouped) and grouped > 1e4
    assert tracer.rays == {}          # the ceiling is not counted as the bake's rays
