"""jaxlm.baker.embree: packet occlusion agrees with embreex's single rays, honours tfar and a shared
direction, masks a partial last packet, and an empty scene occludes nothing."""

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
