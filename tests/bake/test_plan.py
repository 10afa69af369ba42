"""jaxlm.baker.plan and the ray-count rule: only the effects the scene calls for, each light once."""

import numpy as np

from jaxlm.baker.lighting import compute_lighting
from jaxlm.baker.plan import make_plan
from jaxlm.contracts.channels import CHANNELS
from lighting_scenes import grid_samples, make_scene, point, rect, sky, sun

HQ = slice(0, 15)
LQ = slice(15, 30)


def test_delta_only_scene_traces_texels_times_distinct_lights():
    samples = grid_samples(12)
    scene = make_scene([sun(), point(), point((0.5, 0.5, 1.0), configs=("lq",))], occluder=True)
    lighting = compute_lighting(scene, samples, progress=False)
    n = len(samples.position)
    assert lighting.plan.effects == ("delta",)
    assert lighting.rays == {"delta": 3 * n}          # every texel faces every light here
    assert lighting.culled == {"delta": 0}
    assert lighting.stochastic is None and lighting.texels is lighting.delta
    assert "delta" in lighting.timings and "sampled" not in lighting.timings


def test_culled_pairs_are_counted_and_get_no_light():
    samples = grid_samples(10)
    below = sun(direction=(0.0, 0.3, 1.0))               # travels upward: behind every texel
    scene = make_scene([sun(), below], occluder=True)
    lighting = compute_lighting(scene, samples, progress=False)
    n = len(samples.position)
    assert lighting.rays["delta"] == n and lighting.culled["delta"] == n
    alone = compute_lighting(make_scene([sun()], occluder=True), samples, progress=False)
    assert lighting.texels.tobytes() == alone.texels.tobytes()


def test_shared_light_traced_once_and_lq_only_light_only_for_lq():
    samples = grid_samples(10)
    base = compute_lighting(make_scene([sun(), point()], occluder=True), samples, progress=False)
    extra = point((0.5, 0.5, 1.0), intensity=(3.0, 3.0, 3.0), configs=("lq",))
    both = compute_lighting(make_scene([sun(), point(), extra], occluder=True), samples,
                            progress=False)
    n = len(samples.position)
    assert base.rays["delta"] == 2 * n and both.rays["delta"] == 3 * n
    assert both.texels[:, HQ].tobytes() == base.texels[:, HQ].tobytes()
    assert both.texels[:, LQ].tobytes() != base.texels[:, LQ].tobytes()
    b0 = [CHANNELS.index(f"lq.b0.{c}") for c in "rgb"]
    assert (both.texels[:, b0] >= base.texels[:, b0]).all()


def test_same_light_listed_per_config_is_one_emitter():
    samples = grid_samples(8)
    hq = point(intensity=(1.0, 1.0, 1.0), configs=("hq",))
    lq = point(intensity=(2.0, 2.0, 2.0), configs=("lq",))
    scene = make_scene([hq, lq])
    plan = make_plan(scene)
    assert len(plan.emitters) == 1 and plan.emitters[0].sources == (0, 1)
    assert np.array_equal(plan.emitters[0].colors, [[1, 1, 1], [2, 2, 2]])
    lighting = compute_lighting(scene, samples, progress=False)
    assert lighting.rays["delta"] == len(samples.position)
    b = [CHANNELS.index(f"{c}.b1.r") for c in ("hq", "lq")]
    assert np.allclose(lighting.texels[:, b[1]], 2 * lighting.texels[:, b[0]])


def test_stochastic_effects_only_when_called_for():
    samples = grid_samples(6)
    n, spp = len(samples.position), 8
    # bounces > 0 but no lights: nothing to reflect, nothing traced.
    dark = compute_lighting(make_scene([], bounces=2, samples=spp), samples, progress=False)
    assert dark.rays == {} and dark.plan.effects == () and dark.stochastic is None
    # sky without bounces: sky rays only, at most one per texel and sample.
    lit = compute_lighting(make_scene([sky()], samples=spp), samples, progress=False)
    assert set(lit.rays) == {"sky"} and 0.7 * n * spp < lit.rays["sky"] <= n * spp
    # rect: one ray per sample above the horizon and on the emitting side; all of them here.
    area = compute_lighting(make_scene([rect()], samples=spp), samples, progress=False)
    assert area.rays == {"rect": n * spp} and area.culled == {"rect": 0}
    # a rect facing away from every texel is culled texel by texel.
    away = compute_lighting(make_scene([rect(facing_down=False)], samples=spp), samples,
                            progress=False)
    assert away.rays.get("rect", 0) == 0 and away.culled == {"rect": n}
    assert not away.texels.any()
    gi = compute_lighting(make_scene([sun()], occluder=True, bounces=1, samples=spp), samples,
                          progress=False)
    assert set(gi.rays) == {"delta", "indirect.path", "indirect.nee"}
    assert gi.stochastic is not None


def test_black_light_is_dropped_and_plan_prints():
    scene = make_scene([sun(irradiance=(0, 0, 0)), point(), sky(configs=("lq",)), rect()],
                       bounces=1)
    plan = make_plan(scene)
    assert plan.dropped == (0,)
    assert [e.type for e in plan.emitters] == ["point", "rect", "sky"]
    assert plan.effects == ("delta", "rect", "sky", "indirect")
    text = str(plan)
    for word in ("point", "rect", "sky", "indirect", "dropped"):
        assert word in text
