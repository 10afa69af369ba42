"""The Mitsuba reference itself, checked on cases with a known answer (so that the baker is
compared against something tested)."""

import json
from dataclasses import replace

import numpy as np
import pytest

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import N_CHANNELS
from jaxlm.reference import mitsuba as mitsuba_ref

pytestmark = pytest.mark.mitsuba

if reason := mitsuba_ref.unavailable():
    pytest.skip(reason, allow_module_level=True)

# Valve's RNM basis in tangent space; with the frame (x, y, z) of a z-up plane it is world space.
RNM = np.array([[0.81649661, 0.0, 0.57735026],
                [-0.40824822, 0.70710677, 0.57735026],
                [-0.40824822, -0.70710677, 0.57735026]])
COS_TILT = 0.57735026          # b_k·n
SKY_LOBE = np.pi * (1 + COS_TILT) / 2   # ∫_{n-hemisphere} max(0, b·ω) dω: a plane tilted by acos(b·n) under a uniform sky


def square(half: float, z: float = 0.0, flip: bool = False):
    """Two triangles: the square [-half, half]² at height z, facing +z (or -z when flip)."""
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]], np.float32)
    f = np.array([[0, 2, 1], [0, 3, 2]] if flip else [[0, 1, 2], [0, 2, 3]], np.int32)
    return v, f


def toy_baked(meshes, lights, positions, facing_down=False, bounces=0, albedo=0.5) -> Baked:
    """A bake of meshes [(v, f)] with samples at `positions` on z-up (or z-down) planes; its
    texels are zero and every sample sits on atlas pixel (0, 0) (the reference reads neither)."""
    verts, faces, offset = [], [], 0
    for v, f in meshes:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    n = len(positions)
    flip = np.diag([1.0, -1.0, -1.0]) if facing_down else np.eye(3)   # a right-handed frame
    return Baked(
        texels=np.zeros((n, N_CHANNELS), np.float32), texel_xy=np.zeros((n, 2), np.int32),
        atlas_size=np.array([1, 1], np.int32),
        mesh_vertices=np.concatenate(verts).astype(np.float32),
        mesh_faces=np.concatenate(faces).astype(np.int32),
        mesh_albedo=np.full((sum(len(f) for f in faces), 3), albedo, np.float32),
        scene_json=json.dumps({"lights": lights, "bake": {"bounces": bounces}}),
        position=np.asarray(positions, np.float32),
        normal=np.tile(flip[:, 2], (n, 1)).astype(np.float32),
        basis=np.tile(RNM @ flip.T, (n, 1, 1)).astype(np.float32),
    )


def grid_points(n, half=0.8, z=0.0, seed=0):
    xy = np.random.default_rng(seed).uniform(-half, half, (n, 2))
    return np.c_[xy, np.full(n, z)]


def test_directional_light_unshadowed_and_shadowed():
    direction = np.array([0.3, -0.2, -1.0])
    blocker = square(0.4, z=1.0)
    pts = grid_points(200)
    baked = toy_baked([square(10), blocker],
                      [{"type": "directional", "direction": direction.tolist(), "irradiance": [1, 2, 3]}], pts)
    got = mitsuba_ref.reference_effects(baked, "hq", np.arange(len(pts)))
    assert set(got) == {"delta"}
    to_light = -direction / np.linalg.norm(direction)
    # shadow of the blocker on z=0: a point is shadowed when its ray toward the light meets |x|,|y| < 0.25 at z=1
    hit = pts[:, :2] + to_light[:2] / to_light[2] * 1.0
    lit = ~np.all(np.abs(hit) < 0.4, axis=1)
    far = np.all(np.abs(np.abs(hit) - 0.25) > 1e-3, axis=1)       # away from the shadow edge
    expected = lit[:, None, None] * np.maximum(RNM @ to_light, 0)[None, :, None] * np.array([1, 2, 3])
    assert lit.sum() > 20 and (~lit).sum() > 20
    np.testing.assert_allclose(got["delta"].value[far], expected[far], rtol=1e-5, atol=1e-6)


def test_point_light_inverse_square_and_config_filter():
    light = np.array([0.2, 0.1, 1.5])
    pts = grid_points(100)
    lights = [{"type": "point", "position": light.tolist(), "intensity": [5, 5, 5], "configs": ["lq"]}]
    baked = toy_baked([square(10)], lights, pts)
    got = mitsuba_ref.reference_irradiance(baked, "lq", np.arange(len(pts)))
    to_light = light - pts
    d2 = (to_light ** 2).sum(1)
    cos_b = np.maximum(to_light @ RNM.T / np.sqrt(d2)[:, None], 0)
    np.testing.assert_allclose(got, (5 * cos_b / d2[:, None])[..., None].repeat(3, 2), rtol=1e-5)
    assert not np.any(mitsuba_ref.reference_irradiance(baked, "hq", np.arange(len(pts))))


def test_uniform_sky_on_open_plane():
    pts = grid_points(64)
    baked = toy_baked([square(10)], [{"type": "sky", "radiance": [1, 2, 3]}], pts)
    got = mitsuba_ref.reference_effects(baked, "hq", np.arange(len(pts)), spp=2048, seed=3)["sky"]
    expected = SKY_LOBE * np.array([1, 2, 3])
    np.testing.assert_allclose(got.value, np.broadcast_to(expected, got.value.shape), rtol=5e-3)


def test_sky_is_deterministic_per_seed():
    pts = grid_points(16)
    baked = toy_baked([square(10), square(0.3, z=0.5)], [{"type": "sky", "radiance": [1, 1, 1]}], pts)
    a, b, c = (mitsuba_ref.reference_irradiance(baked, "hq", np.arange(16), spp=64, seed=s) for s in (1, 1, 2))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def _rect_quadrature(p, half, height, radiance, m=300):
    """∫ over the emitter square (|x|,|y| < half at z=height, facing down) of
    L max(0, b_k·ω) cos_l / d² dA at points p on z=0, midpoint rule."""
    g = (np.arange(m) + 0.5) / m * 2 * half - half
    x, y = np.meshgrid(g, g)
    q = np.c_[x.ravel(), y.ravel(), np.full(x.size, height)]
    out = []
    for pi in p:
        w = q - pi
        d2 = (w ** 2).sum(1)
        w /= np.sqrt(d2)[:, None]
        cos_l = w[:, 2]                       # the emitter faces -z: cos at the light = ω_z
        out.append(radiance * (np.maximum(w @ RNM.T, 0) * (cos_l / d2)[:, None]).sum(0) * (2 * half / m) ** 2)
    return np.array(out)


def test_rect_light_matches_quadrature():
    pts = grid_points(12, half=1.5, seed=4)
    # [-1,1]² scaled by 0.5, turned to face -z (local +z → world -z), lifted to z = 1
    transform = [[0.5, 0, 0, 0], [0, -0.5, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]
    baked = toy_baked([square(10)], [{"type": "rect", "transform": transform, "radiance": [2, 2, 2]}], pts)
    got = mitsuba_ref.reference_effects(baked, "hq", np.arange(len(pts)), spp=2048, seed=5)
    assert set(got) == {"area"}
    expected = _rect_quadrature(pts, 0.5, 1.0, 2.0)
    np.testing.assert_allclose(got["area"].value[..., 0], expected, rtol=1e-2, atol=1e-6)


def test_rect_light_emits_one_side_only():
    pts = grid_points(8)
    up = [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 1.0], [0, 0, 0, 1]]   # faces +z, away from the plane
    baked = toy_baked([square(10)], [{"type": "rect", "transform": up, "radiance": [2, 2, 2]}], pts)
    assert not np.any(mitsuba_ref.reference_irradiance(baked, "hq", np.arange(8), spp=64))


@pytest.mark.parametrize("bounces", [1, 2])
def test_one_bounce_from_lit_ground(bounces):
    """Points facing down at z=1 over a wide ground of albedo ρ under a vertical sun E: the
    ground's radiance is ρE/π, so b_k = ρE/π · π(1 + b·n)/2; with nothing else in the scene a
    second bounce adds nothing, and the sun itself is below the points' hemisphere."""
    rho, sun = 0.5, 3.0
    pts = grid_points(32, z=1.0)
    baked = toy_baked([square(2000)], [{"type": "directional", "direction": [0, 0, -1], "irradiance": [sun] * 3}],
                      pts, facing_down=True, bounces=bounces, albedo=rho)
    got = mitsuba_ref.reference_effects(baked, "hq", np.arange(len(pts)), spp=1024, seed=6)
    assert not np.any(got["delta"].value)
    expected = rho * sun / np.pi * SKY_LOBE
    np.testing.assert_allclose(got["indirect"].value, np.full(got["indirect"].value.shape, expected), rtol=1e-2)


def test_no_bounces_means_no_indirect_effect():
    pts = grid_points(8, z=1.0)
    baked = toy_baked([square(10)], [{"type": "directional", "direction": [0, 0, -1], "irradiance": [1] * 3}],
                      pts, facing_down=True, bounces=0)
    got = mitsuba_ref.reference_effects(baked, "hq", np.arange(8))
    assert set(got) == {"delta"} and not np.any(got["delta"].value)


def test_rect_light_with_reflected_transform_faces_like_the_baker():
    """det T < 0: our rect faces T e_x × T e_y (here -z, toward the plane), not Mitsuba's T^-T e_z."""
    pts = grid_points(6, half=1.0, seed=7)
    mirrored = [[0.5, 0, 0, 0], [0, -0.5, 0, 0], [0, 0, 1, 1.0], [0, 0, 0, 1]]
    baked = toy_baked([square(10)], [{"type": "rect", "transform": mirrored, "radiance": [2, 2, 2]}], pts)
    got = mitsuba_ref.reference_effects(baked, "hq", np.arange(len(pts)), spp=2048, seed=8)["area"]
    np.testing.assert_allclose(got.value[..., 0], _rect_quadrature(pts, 0.5, 1.0, 2.0), rtol=1e-2, atol=1e-6)


def test_rect_quad_in_the_mesh_is_the_lamp_itself():
    """The baker's mesh holds the lamp's quad (marked by mesh_light): the reference must not add
    a second, coincident surface that would shadow the lamp, yet the lamp must block the sun,
    also in a config where it is switched off."""
    pts = np.array([[0.0, 0.0, 0.0], [0.1, -0.2, 0.0], [3.0, 3.0, 0.0]])
    down = [[0.5, 0, 0, 0], [0, -0.5, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]
    lamp = square(0.5, z=1.0, flip=True)
    lights = [{"type": "rect", "transform": down, "radiance": [2, 2, 2], "configs": ["hq"]},
              {"type": "directional", "direction": [0, 0, -1], "irradiance": [1, 1, 1]}]
    baked = replace(toy_baked([square(10), lamp], lights, pts), mesh_light=np.array([-1, -1, 0, 0]))
    for config in ("hq", "lq"):
        got = mitsuba_ref.reference_effects(baked, config, np.arange(3), spp=2048, seed=9)
        sun = np.maximum(RNM[:, 2], 0)
        np.testing.assert_allclose(got["delta"].value[:, :, 0], [0 * sun, 0 * sun, sun], atol=1e-6)
        if config == "hq":
            np.testing.assert_allclose(got["area"].value[..., 0], _rect_quadrature(pts, 0.5, 1.0, 2.0),
                                       rtol=1e-2, atol=1e-6)
        else:
            assert "area" not in got
    geometric = replace(baked, mesh_light=None)      # found geometrically instead: the same scene
    again = mitsuba_ref.reference_irradiance(geometric, "hq", np.arange(3), spp=2048, seed=9)
    assert np.allclose(again, mitsuba_ref.reference_irradiance(baked, "hq", np.arange(3), spp=2048, seed=9))


def test_lamp_surface_reflects_like_any_surface():
    """Light reflected by a lamp's own quad (switched off) equals that of the same quad as a
    plain mesh: Mitsuba's emitter rectangle must not turn invisible to the indirect rays."""
    down = [[0.5, 0, 0, 0], [0, -0.5, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]
    pts = grid_points(64, half=0.5, seed=10)
    point = {"type": "point", "position": [0, 0, 0.5], "intensity": [1, 1, 1]}
    plain = toy_baked([square(10), square(0.5, z=1.0, flip=True)], [point], pts, bounces=1)
    lamp = replace(plain, mesh_light=np.array([-1, -1, 1, 1]), scene_json=json.dumps(
        {"lights": [point, {"type": "rect", "transform": down, "radiance": [0, 0, 0]}], "bake": {"bounces": 1}}))
    a, b = (mitsuba_ref.reference_effects(d, "hq", np.arange(64), spp=2048, seed=11)["indirect"].value
            for d in (plain, lamp))
    assert a.mean() > 0.05
    np.testing.assert_allclose(b.mean(axis=0), a.mean(axis=0), rtol=2e-2)


def test_dominant_light_is_the_strongest_visible_one():
    """dom/dir: the sun (E = 1 at normal incidence) loses to a point light (I/d² = 4) where the
    point light is visible, and wins in the point light's shadow."""
    pts = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]])
    blocker = square(0.1, z=0.5)
    blocker = (blocker[0] + np.float32([-0.25, 0, 0]), blocker[1])   # above x = -0.25, shadows the 2nd point
    lights = [{"type": "directional", "direction": [0, 0, -1], "irradiance": [1, 1, 1]},
              {"type": "point", "position": [0.0, 0.0, 1.0], "intensity": [5, 5, 5]}]
    baked = toy_baked([square(10), blocker], lights, pts)
    dom, direction = mitsuba_ref.reference_dominant(baked, "hq", np.arange(2))
    to_point = np.array([-0.5, 0.0, 1.0]) / np.sqrt(1.25)
    np.testing.assert_allclose(dom[0], 5 / 1.25 * to_point[2], rtol=1e-5)
    np.testing.assert_allclose(direction[0], to_point, atol=1e-5)
    np.testing.assert_allclose(dom[1], 1.0, rtol=1e-6)
    np.testing.assert_allclose(direction[1], [0, 0, 1], atol=1e-6)
