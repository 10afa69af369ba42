"""jaxlm.baker.direct through compute_lighting: analytic values, hard cases, determinism."""

import dataclasses

import numpy as np
import pytest

from jaxlm.baker.lighting import combine, compute_lighting
from jaxlm.contracts.channels import CHANNELS
from lighting_scenes import RNM, box, grid_samples, make_scene, point, rect, sky, sun


def cols(config, name):
    axes = "xyz" if name == "dir" else "rgb"
    return [CHANNELS.index(f"{config}.{name}.{a}") for a in axes]


def basis_values(texels, config="hq"):
    """(N, 3 k, 3 rgb) from (N, 30)."""
    return np.stack([texels[:, cols(config, f"b{k}")] for k in range(3)], axis=1)


def hemisphere_grid(n=500):
    """Midpoint rule on the upper hemisphere in (cos θ, φ): directions (n·2n, 3), dω."""
    mu = (np.arange(n) + 0.5) / n
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    m, p = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1 - m * m)
    omega = np.stack([s * np.cos(p), s * np.sin(p), m], -1).reshape(-1, 3)
    return omega, (1.0 / n) * (2 * np.pi / (2 * n))


def hits_box(origin, omega, lo, hi):
    """(n,) bool: do rays from origin (3,) along omega (n, 3) hit the box [lo, hi]? (slabs)"""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo) - origin) / omega
        t2 = (np.asarray(hi) - origin) / omega
    near = np.nanmax(np.minimum(t1, t2), axis=1)
    far = np.nanmin(np.maximum(t1, t2), axis=1)
    return (far >= np.maximum(near, 0))


def hemisphere_quadrature(axis_vectors, origin=None, box_lo=None, box_hi=None, n=500):
    """∫_{z>0} V(ω) max(0, a·ω) dω for each row a, V = 0 where the ray from origin hits the box."""
    omega, d_omega = hemisphere_grid(n)
    visible = np.ones(len(omega))
    if origin is not None:
        visible = ~hits_box(origin, omega, box_lo, box_hi)
    return np.maximum(omega @ np.asarray(axis_vectors).T, 0).T @ visible * d_omega


def test_unshadowed_directional_light_is_exact():
    samples = grid_samples(8)
    light = sun(direction=(0.3, 0.2, -1.0), irradiance=(1.0, 2.0, 3.0))
    t = compute_lighting(make_scene([light]), samples, progress=False).texels
    l = -light.direction
    expected = np.maximum(RNM @ l, 0)[:, None] * light.color            # (k, rgb)
    assert np.allclose(basis_values(t), expected, rtol=1e-6, atol=0)
    assert np.allclose(t[:, cols("hq", "dom")], l[2] * light.color, rtol=1e-6)
    assert np.allclose(t[:, cols("lq", "dir")], l, rtol=1e-6)


def test_point_light_is_intensity_over_distance_squared():
    samples = grid_samples(8)
    light = point(position=(0.2, -0.1, 1.5), intensity=(2.0, 1.0, 0.5))
    t = compute_lighting(make_scene([light]), samples, progress=False).texels
    v = light.position - samples.position
    d = np.linalg.norm(v, axis=1)
    l = v / d[:, None]
    expected = (np.maximum(l @ RNM.T, 0) / d[:, None] ** 2)[:, :, None] * light.color
    assert np.allclose(basis_values(t, "lq"), expected, rtol=1e-5)
    assert np.allclose(t[:, cols("hq", "dir")], l, rtol=1e-5, atol=1e-6)


def test_occluder_casts_a_hard_shadow_and_dom_picks_the_strongest_light():
    samples = grid_samples(16)
    straight = sun(direction=(0, 0, -1), irradiance=(1, 1, 1))
    weak = sun(direction=(0.5, 0, -1), irradiance=(0.1, 0.1, 0.1))
    t = compute_lighting(make_scene([straight, weak], occluder=True), samples,
                         progress=False).texels
    x, y = samples.position[:, 0], samples.position[:, 1]
    under = (abs(x) < 0.24) & (abs(y) < 0.24)
    clear = (abs(x) > 0.26) | (abs(y) > 0.26)
    dom = t[:, cols("hq", "dom")][:, 0]
    assert np.allclose(dom[clear & (x < -0.9)], 1.0, rtol=1e-6)
    assert (dom[under] < 0.2).all()                 # only the weak light can get under the box
    dirs = t[:, cols("hq", "dir")]
    assert np.allclose(dirs[clear & (x < -0.9)], [0, 0, 1], atol=1e-6)


def test_light_inside_geometry_is_fully_shadowed():
    samples = grid_samples(8)
    inside = point(position=(0.0, 0.0, 0.6))         # inside the closed occluder box
    lighting = compute_lighting(make_scene([inside], occluder=True), samples, progress=False)
    assert np.isfinite(lighting.texels).all() and not lighting.texels.any()
    assert lighting.rays["delta"] == len(samples.position)


def test_point_light_on_the_surface_gives_no_nan():
    samples = grid_samples(9, extent=0.8)            # odd grid: one texel at the origin
    assert np.any(np.all(samples.position == 0, axis=1))
    on_surface = point(position=(0.0, 0.0, 0.0))
    lighting = compute_lighting(make_scene([on_surface]), samples, progress=False)
    assert np.isfinite(lighting.texels).all() and not lighting.texels.any()
    assert lighting.culled["delta"] == len(samples.position)   # n·l = 0 or d = 0: no ray
    just_above = point(position=(0.0, 0.0, 1e-4))
    t = compute_lighting(make_scene([just_above]), samples, progress=False).texels
    assert np.isfinite(t).all() and t.max() > 1e6


def test_no_lights_gives_zeros():
    lighting = compute_lighting(make_scene([], bounces=1), grid_samples(6), progress=False)
    assert lighting.texels.shape == (36, 30) and lighting.texels.dtype == np.float32
    assert not lighting.texels.any() and lighting.rays == {}


def test_shadow_boundary_is_deterministic_and_finite():
    samples = grid_samples(8)
    position = samples.position.copy()
    position[:8, 0], position[8:16, 0], position[16:24, 1] = 0.25, -0.25, 0.25   # box edges
    samples = dataclasses.replace(samples, position=position)
    scene = make_scene([sun(direction=(0, 0, -1)), rect(half=0.1, centre=(0.25, 0.0, 1.5))],
                       occluder=True, samples=8)
    a = compute_lighting(scene, samples, progress=False).texels
    b = compute_lighting(scene, samples, progress=False, threads=1).texels
    assert np.isfinite(a).all() and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("scale", [1e-3, 1e4])
def test_scene_scale_does_not_change_the_light(scale):
    samples = grid_samples(10)
    lights = [sun(), point(intensity=(2.0, 1.0, 0.5)), sky()]
    ref = compute_lighting(make_scene(lights, occluder=True, samples=8), samples,
                           progress=False).texels
    scaled_point = point(position=np.array([0.2, -0.1, 1.5]) * scale,
                         intensity=np.array([2.0, 1.0, 0.5]) * scale ** 2)
    scene = make_scene([sun(), scaled_point, sky()], occluder=True, scale=scale, samples=8)
    scaled_samples = grid_samples(10, scale=scale)
    a = compute_lighting(scene, scaled_samples, progress=False).texels
    b = compute_lighting(scene, scaled_samples, progress=False, threads=1).texels
    assert np.isfinite(a).all() and a.tobytes() == b.tobytes()
    assert np.allclose(a, ref, rtol=1e-4, atol=1e-5)


def test_sampled_effects_same_bytes_for_any_thread_count_and_seed_matters():
    samples = grid_samples(12)
    scene = make_scene([sky(), rect(), sun()], occluder=True, samples=16, bounces=1)
    runs = [compute_lighting(scene, samples, progress=False, threads=t).texels for t in (1, 2, 4)]
    assert all(r.tobytes() == runs[0].tobytes() for r in runs)
    other = make_scene([sky(), rect(), sun()], occluder=True, samples=16, bounces=1, seed=1)
    assert compute_lighting(other, samples, progress=False).texels.tobytes() != runs[0].tobytes()


def test_sky_on_open_plane_matches_quadrature():
    samples = grid_samples(16)
    light = sky(radiance=(0.5, 0.7, 1.0))
    lighting = compute_lighting(make_scene([light], samples=32), samples, progress=False)
    t = lighting.texels
    reference = hemisphere_quadrature(RNM)[:, None] * light.color         # (k, rgb)
    # unoccluded uniform light: the self-normalised estimator has no noise at all
    assert np.allclose(basis_values(t), reference, rtol=1e-4)
    # dom: irradiance π L at n; dir: the mean direction, straight up.
    assert np.allclose(t[:, cols("hq", "dom")], np.pi * light.color, rtol=1e-6)
    assert np.allclose(t[:, cols("hq", "dir")].mean(axis=0), [0, 0, 1], atol=0.02)
    assert lighting.texels is not lighting.delta and not lighting.delta.any()


def test_sky_under_an_occluder_matches_quadrature():
    samples = grid_samples(4, extent=0.5)
    lighting = compute_lighting(make_scene([sky(radiance=(1, 1, 1))], occluder=True, samples=64),
                                samples, progress=False)
    got = basis_values(lighting.texels)[:, :, 0]
    ref = np.array([hemisphere_quadrature(RNM, p + [0, 0, 1e-9], (-0.25, -0.25, 0.5),
                                          (0.25, 0.25, 0.75), n=200) for p in samples.position])
    assert (ref < 0.9 * hemisphere_quadrature(RNM)).any()         # the box shadows them
    rel = np.abs(got / ref - 1)
    assert np.median(rel) < 0.04 and rel.max() < 0.15
    assert abs(got.sum() / ref.sum() - 1) < 0.01


def test_rect_light_matches_area_quadrature_and_is_separated_as_stochastic():
    samples = grid_samples(8, extent=0.5)
    light = rect(centre=(0.1, 0.0, 0.7), half=0.3, radiance=(3.0, 2.0, 1.0))
    lighting = compute_lighting(make_scene([light, sun()], samples=64), samples, progress=False)
    # reference: ∫_A L max(0, b_k·ω) cos_L / r² dA on a fine grid of the emitter
    g = (np.arange(150) + 0.5) / 150 * 0.6 - 0.3
    gx, gy = np.meshgrid(g + 0.1, g, indexing="ij")
    y = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 0.7)], 1)
    dA = (0.6 / 150) ** 2
    v = y[None] - samples.position[:, None]
    r = np.linalg.norm(v, axis=2)
    omega = v / r[..., None]
    weight = omega[..., 2] * dA / r ** 2                               # cos_L = ω·(+z)
    ref = np.einsum("ny,nyk->nk", weight, np.maximum(omega @ RNM.T, 0))[:, :, None] * light.color
    stoch = lighting.stochastic
    got = basis_values(stoch)
    assert np.median(np.abs(got / ref - 1)) < 0.03
    assert np.allclose(got.sum(axis=0), ref.sum(axis=0), rtol=0.01)
    # the sun part stays exact in `delta`, and combine() rebuilds texels
    l = -sun().direction
    assert np.allclose(basis_values(lighting.delta), np.maximum(RNM @ l, 0)[:, None] * sun().color,
                       rtol=1e-6)
    assert combine(lighting.delta, lighting.stochastic).tobytes() == lighting.texels.tobytes()
    assert np.allclose(basis_values(lighting.texels), got + basis_values(lighting.delta),
                       rtol=1e-6)
