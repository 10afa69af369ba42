"""jaxlm.baker.embree: packet occlusion and closest hits agree with embreex's single rays, honour
tfar and a shared direction, mask a partial last packet, and an empty scene hits nothing."""

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh

from jaxlm.baker.embree import EmbreeScene
from lighting_scenes import box, merge, quad


def _random_rays(n, seed=0):
    rng = np.random.default_rng(seed)
    origin = rng.uniform(-2, 2, (n, 3)).astype(np.float32)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return origin, direction.astype(np.float32), rng.uniform(0.1, 5, n).astype(np.float32)


def test_packets_agree_with_embreex_single_rays():
    v, f = merge(quad(), box((-0.3, -0.3, 0.2), (0.3, 0.3, 0.6)))
    reference = rtcs.EmbreeScene()
    TriangleMesh(reference, v.astype(np.float32), f.astype(np.int32))
    origin, direction, tfar = _random_rays(4003)            # not a multiple of 8
    expected = reference.run(origin, direction, dists=tfar.copy(), query="OCCLUDED") != -1
    got = EmbreeScene(v, f).occluded(origin, direction, tfar)
    assert 0.05 < expected.mean() < 0.95
    assert np.array_equal(got, expected)


def test_tfar_and_a_shared_direction():
    v, f = merge(quad())                                    # the z = 0 square
    scene = EmbreeScene(v, f, quality="high")
    origin = np.array([[0.1, 0.1, 1.0], [0.1, 0.1, 1.0], [5.0, 5.0, 1.0]], np.float32)
    down = np.array([[0.0, 0.0, -1.0]], np.float32)
    hit = scene.occluded(origin, down, np.array([2.0, 0.9, 2.0], np.float32))
    assert hit.tolist() == [True, False, False]


def test_an_empty_scene_occludes_nothing():
    scene = EmbreeScene(np.zeros((0, 3)), np.zeros((0, 3), int))
    origin, direction, tfar = _random_rays(10)
    assert not scene.occluded(origin, direction, tfar).any()


def test_packet_closest_hits_agree_with_embreex_single_rays():
    v, f = merge(quad(), box((-0.3, -0.3, 0.2), (0.3, 0.3, 0.6)))
    reference = rtcs.EmbreeScene()
    TriangleMesh(reference, v.astype(np.float32), f.astype(np.int32))
    origin, direction, tfar = _random_rays(4003, seed=1)
    expected = reference.run(origin, direction, dists=tfar.copy(), query="INTERSECT", output=True)
    t, face, u, v_ = EmbreeScene(v, f).intersect(origin, direction, tfar)
    hit = expected["primID"] != -1
    assert 0.05 < hit.mean() < 0.95
    assert np.array_equal(face, expected["primID"])
    # the packet and single-ray kernels round differently: a few ulps apart
    assert np.allclose(t[hit], expected["tfar"][hit], rtol=1e-5) and np.isinf(t[~hit]).all()
    assert np.allclose(u[hit], expected["u"][hit], atol=1e-5)
    assert np.allclose(v_[hit], expected["v"][hit], atol=1e-5)
    assert not u[~hit].any() and not v_[~hit].any()
    # a shared direction, and an empty scene that hits nothing
    down = np.array([[0.0, 0.0, -1.0]], np.float32)
    t, face, _, _ = EmbreeScene(v, f).intersect(origin[:5] * 0 + [0.1, 0.1, 2.0], down, tfar[:5] * 0 + 10)
    assert np.allclose(t, 1.4) and (face >= 2).all()
    empty = EmbreeScene(np.zeros((0, 3)), np.zeros((0, 3), int)).intersect(origin, direction, tfar)
    assert (empty[1] == -1).all()
