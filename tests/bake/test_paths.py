"""jaxlm.baker.paths, the compiled sampled and indirect passes: the same bytes whatever the thread
count and chunking, one hashed random stream as documented, ray counts that follow the plan's
rule."""

import zlib

import numpy as np

from jaxlm.baker import lighting, sampling
from jaxlm.baker.lighting import compute_lighting
from lighting_scenes import box, grid_samples, make_scene, point, rect, sky, sun

MASK = (1 << 64) - 1


def _mix(x: int) -> int:
    """splitmix64's finaliser in Python integers (the reference for the compiled hash)."""
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & MASK
    return x ^ (x >> 31)


def test_uniform_is_splitmix64_of_seed_stream_index_and_dimension():
    import numba

    @numba.njit
    def draw(key, index, dim):
        return sampling.uniform(key, index, dim)

    for seed, stream, index, dim in [(0, "sky", 0, 0), (7, "rect1", 123_456_789, 1),
                                     (2 ** 31 - 1, "indirect1.0.order", 2 ** 40 + 3, 5)]:
        key = (seed * 0x9E3779B97F4A7C15 + zlib.crc32(stream.encode())) & MASK
        assert int(sampling.stream_key(seed, stream)) == key
        h = _mix(((index * 0x9E3779B97F4A7C15) & MASK) ^ key)
        bits = _mix((h + (dim + 1) * 0x9E3779B97F4A7C15) & MASK)
        assert draw(np.uint64(key), index, dim) == (bits >> 11) / 2.0 ** 53


def _gi_scene(bounces=2, samples=32):
    lights = [sun(), point(configs=("lq",)), rect(centre=(0.3, 0.0, 1.2)), sky()]
    return make_scene(lights, occluder=True, bounces=bounces, samples=samples,
                      extra=[box((0.5, -0.9, 0.0), (0.9, -0.5, 0.4))])


def test_gi_bytes_do_not_depend_on_threads_or_chunking(monkeypatch):
    samples = grid_samples(12)
    scene = _gi_scene()
    reference = compute_lighting(scene, samples, progress=False, threads=2)
    assert {"rect", "sky", "indirect.path", "indirect.nee"} <= set(reference.rays)
    # 7 texels per work item: chunks cut through rows and packets
    monkeypatch.setattr(lighting, "PATHS_CHUNK", 7 * 32 + 5)
    for threads in (1, 3):
        again = compute_lighting(scene, samples, progress=False, threads=threads)
        assert again.texels.tobytes() == reference.texels.tobytes()
        assert again.stochastic.tobytes() == reference.stochastic.tobytes()
        assert again.variance.tobytes() == reference.variance.tobytes()
        assert again.rays == reference.rays and again.culled == reference.culled
    assert np.isfinite(reference.variance).all() and (reference.variance > 0).any()


def test_sampled_rays_follow_the_plan_rule():
    # texels facing up under a sky: one sky ray per sample whose direction is above the
    # horizon (most of them: the b_k lobes lean 35° off n), one rect ray per sample on the
    # emitting side (the rect reaches every texel: none culled)
    samples = grid_samples(8)
    n = len(samples.position) * 32
    result = compute_lighting(_gi_scene(bounces=0), samples, progress=False)
    assert 0.7 * n < result.rays["sky"] <= n
    assert result.culled["rect"] == 0 and 0 < result.rays["rect"] <= n
    assert "indirect.path" not in result.rays


def test_a_stop_request_ends_a_gi_pass_within_a_second(monkeypatch):
    import time

    import pytest

    from jaxlm.contracts.interrupts import clear_interrupt, request_interrupt

    # the stop is asked from inside the indirect pass's first work item, so the test does not
    # depend on how fast this machine traces: 128 work items follow it, at most 2 per thread
    # of them already queued
    samples = grid_samples(128)                    # 16,384 texels x 256 paths, 128 texels an item
    scene = _gi_scene(bounces=2, samples=256)
    asked = []
    indirect_chunk = lighting.indirect_chunk

    def first_item_asks_to_stop(*args, **kwargs):
        if not asked:
            asked.append(time.perf_counter())
            request_interrupt()
        return indirect_chunk(*args, **kwargs)

    monkeypatch.setattr(lighting, "indirect_chunk", first_item_asks_to_stop)
    try:
        with pytest.raises(KeyboardInterrupt):
            compute_lighting(scene, samples, progress=False, threads=2)
        stopped = time.perf_counter()
    finally:
        clear_interrupt()
    assert asked and stopped - asked[0] < 1.0
