"""jaxlm.baker.kernels' delta-pass loops: the same rays and visibility as the per-light loop, Tracer.offset
and Tracer.occluded, and a delta pass whose bytes do not depend on chunking, threads or black
lights."""

import numpy as np

from jaxlm.baker import kernels, lighting
from jaxlm.baker.lighting import compute_lighting
from jaxlm.baker.trace import Tracer
from jaxlm.contracts.channels import CHANNELS
from lighting_scenes import grid_samples, make_scene, merge, point, quad, sun


def test_packet_rays_match_the_per_light_rays_and_the_tracer_offsets():
    rng = np.random.default_rng(3)
    position = rng.uniform(-1, 1, (500, 3))
    normal = rng.normal(size=(500, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    v, f = merge(quad())
    tracer = Tracer(v * 3, f)
    eps = tracer.eps(position)
    # a point light on texel 0, one just inside 2 eps of texel 1 (both culled there), a sun
    near = position[1] + 1.5 * eps[1] * normal[1]
    kinds = np.array([kernels.POINT, kernels.DIRECTIONAL, kernels.POINT, kernels.POINT])
    vecs = np.array([position[0], [0.3, 0.8, -0.52], near, [0.5, 2.0, 0.1]])
    vecs[1] /= np.linalg.norm(vecs[1])
    visible = np.empty((len(kinds), len(position)), bool)
    texel_xy = rng.integers(0, 40, (len(position), 2)).astype(np.int32)
    traced = kernels.trace_delta(tracer.packet(), position, normal, texel_xy, *tracer.eps_terms,
                                 kinds, vecs, visible)
    assert not visible[0, 0] and not visible[2, 1]
    offsets = tracer.offset(position, normal)
    total = 0
    for j, (kind, vec) in enumerate(zip(kinds, vecs)):
        index, o, l, t, _, _ = kernels.delta_light_rays(kind, vec, position, normal, eps)
        assert o.tobytes() == offsets[index].tobytes()
        expected = np.zeros(len(position), bool)
        expected[index] = ~tracer.occluded(o, l.astype(np.float32), t, "test")
        assert np.array_equal(visible[j], expected)
        total += len(index)
    assert traced == total and 0 < total < visible.size
    assert 0 < visible.sum() < total          # the quad shadows some rays, not all


def test_delta_pass_bytes_do_not_depend_on_chunking_or_threads(monkeypatch):
    samples = grid_samples(24)
    scene = make_scene([sun(), point(), point(position=(-0.4, 0.3, 0.7), configs=("lq",))],
                       occluder=True)
    reference = compute_lighting(scene, samples, progress=False).texels
    monkeypatch.setattr(lighting, "DELTA_CHUNK", 37)
    for threads in (1, 3):
        again = compute_lighting(scene, samples, progress=False, threads=threads)
        assert again.texels.tobytes() == reference.tobytes()
        assert again.rays["delta"] + again.culled["delta"] == 3 * len(samples.position)


def test_a_light_black_in_a_config_leaves_that_config_as_without_it():
    samples = grid_samples(16)
    lights = [sun(), point()]
    lq_extra = point(position=(-0.4, 0.3, 0.7), intensity=(5.0, 1.0, 0.0), configs=("lq",))
    with_extra = compute_lighting(make_scene(lights + [lq_extra], occluder=True), samples,
                                  progress=False).texels
    without = compute_lighting(make_scene(lights, occluder=True), samples,
                               progress=False).texels
    hq = [i for i, name in enumerate(CHANNELS) if name.startswith("hq.")]
    lq = [i for i, name in enumerate(CHANNELS) if name.startswith("lq.")]
    assert with_extra[:, hq].tobytes() == without[:, hq].tobytes()
    assert not np.array_equal(with_extra[:, lq], without[:, lq])


def test_tile_order_groups_texels_by_atlas_tile_and_keeps_row_order_within():
    rng = np.random.default_rng(5)
    xy = np.unique(rng.integers(0, 60, (900, 2)), axis=0)[:, ::-1].astype(np.int32)  # by row
    order = kernels.tile_order(xy)
    assert np.array_equal(np.sort(order), np.arange(len(xy)))
    tile = (xy[order, 1] // kernels.TILE) * 1000 + xy[order, 0] // kernels.TILE
    assert np.all(np.diff(tile) >= 0)
    within = order[tile == tile[len(tile) // 2]]
    assert len(within) > 1 and np.all(np.diff(within) > 0)
