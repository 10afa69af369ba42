"""jaxlm.baker.unwrap, jaxlm.baker.raster, jaxlm.baker.frames: atlas, coverage, frames, RNM basis, anti-leak."""

import numpy as np
import pytest

from jaxlm.baker.frames import RNM_TANGENT_SPACE, rnm_basis, tangent_frames, texture_tangents
from jaxlm.baker.raster import BARY_INSET, cover, rasterize, sample_geometry
from jaxlm.baker.scene import builtin_scene, scene_from_dict, with_settings
from jaxlm.baker.trace import Tracer
from jaxlm.baker.unwrap import unwrap


def test_cover_quad_owns_every_texel_once():
    # two triangles tiling an 8x6 atlas exactly; centres on the shared diagonal go to one face
    quad = np.array([[0, 0], [8, 0], [8, 6], [0, 6]], dtype=np.float64)
    uv = quad[[[0, 1, 2], [0, 2, 3]]]
    cov = cover(uv, (8, 6), np.ones(2))
    flat = cov.texel_xy[:, 1] * 8 + cov.texel_xy[:, 0]
    assert len(flat) == 48 and len(np.unique(flat)) == 48
    assert np.all(np.diff(flat) > 0)                       # sorted by pixel index
    np.testing.assert_allclose(cov.bary.sum(axis=1), 1.0)
    assert (cov.bary >= 0).all()


def test_cover_triangle_matches_centre_rule():
    tri = np.array([[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]])
    cov = cover(tri, (16, 16), np.ones(1))
    x, y = np.meshgrid(np.arange(16) + 0.5, np.arange(16) + 0.5)
    expected = int(((x + y) <= 10).sum())
    assert len(cov.face) == expected
    # reconstruct the texel centres from the barycentrics: exact but for the edge inset
    centres = np.einsum("nc,cx->nx", cov.bary, tri[0])
    np.testing.assert_allclose(centres, cov.texel_xy + 0.5, rtol=0, atol=3 * BARY_INSET * 10)
    assert (cov.bary >= BARY_INSET * 0.99).all()           # no sample on an edge


def test_tiny_thin_and_degenerate_triangles():
    tri = np.array([
        [[2.2, 2.2], [2.3, 2.2], [2.2, 2.3]],     # tiny: contains no texel centre
        [[5.0, 5.0], [6.0, 6.0], [7.0, 7.0]],     # zero UV area (but a world surface)
        [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]],     # collapsed to a point, zero world area
        [[0.2, 0.1], [7.8, 0.1], [7.8, 0.3]],     # a sliver along row 0, below every centre
    ])
    cov = cover(tri, (8, 8), np.array([1e-3, 1e-3, 0.0, 1e-3]))
    owned = {tuple(xy): f for xy, f in zip(cov.texel_xy.tolist(), cov.face.tolist())}
    # the tiny one gets its texel, the sliver every texel it overlaps (conservatively), the
    # zero-UV-area face its centroid's texel, the zero-area face nothing
    assert owned == {(2, 2): 0, (6, 6): 1, **{(x, 0): 3 for x in range(8)}}
    assert (cov.bary >= 0).all()
    np.testing.assert_allclose(cov.bary.sum(axis=1), 1.0)
    # the sliver's samples lie on it, at the point nearest each texel centre's column
    on_sliver = np.einsum("nc,cx->nx", cov.bary[cov.face == 3], tri[3])
    assert (on_sliver[:, 1] <= 0.3 + 1e-12).all() and (on_sliver[:, 1] >= 0.1 - 1e-12).all()
    np.testing.assert_allclose(cov.bary[cov.face == 1], 1 / 3)


def test_unwrap_cornell_is_exact_square_and_keeps_faces():
    scene = builtin_scene("cornell")
    u = unwrap(scene.vertices, scene.faces, resolution=64)
    assert u.atlas_size == (64, 64)
    assert u.uv.min() >= 0 and u.uv.max() <= 1
    np.testing.assert_array_equal(u.vmapping[u.faces], scene.faces)
    assert u.layout.block_align
    # charts start on 4x4 block boundaries: every chart's min pixel corner is a multiple of 4
    px = u.uv[u.faces] * 64
    for c in np.unique(u.chart):
        corner = px[u.chart == c].reshape(-1, 2).min(axis=0)
        assert np.all(np.floor(corner + 1e-6) % 4 <= 1)   # padding 1 inside the block


def test_tangent_frames_follow_texture_uvs_else_world_rule():
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2]])
    uv = np.array([[0, 0], [0, 1], [1, 0]], dtype=np.float64)   # u runs along +y, v along +x
    hint, sign = texture_tangents(v, f, uv)
    np.testing.assert_allclose(hint[0] / np.linalg.norm(hint[0]), [0, 1, 0])
    n = np.array([[0.0, 0.0, 1.0]])
    t, b = tangent_frames(n, hint, sign)
    np.testing.assert_allclose(t, [[0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(b, [[1, 0, 0]], atol=1e-12)     # mirrored: b follows dP/dv
    normals = np.array([[0, 0, 1], [0, 1, 0], [0, -1, 0], [1, 0, 0]], dtype=np.float64)
    t, b = tangent_frames(normals, np.zeros((4, 3)), np.ones(4))
    frame = np.stack([t, b, normals], axis=1)
    np.testing.assert_allclose(frame @ frame.transpose(0, 2, 1), np.repeat(np.eye(3)[None], 4, 0), atol=1e-12)
    basis = rnm_basis(normals, t, b)
    np.testing.assert_allclose(np.linalg.norm(basis, axis=2), 1.0, atol=1e-7)
    np.testing.assert_allclose(np.einsum("nkx,nx->nk", basis, normals), 0.57735026, atol=1e-7)
    np.testing.assert_allclose(np.einsum("nkx,nx->nk", basis, t), RNM_TANGENT_SPACE[None, :, 0].repeat(4, 0), atol=1e-7)


def floor_with_box(scale: float = 1.0) -> dict:
    """A 4x4 floor (z=0, normal +z) with a closed unit box resting on it."""
    s = scale
    return {
        "meshes": [
            {"shape": "rectangle", "transform": [[2 * s, 0, 0, 0], [0, 2 * s, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
            {"shape": "cube", "transform": [[0.5 * s, 0, 0, 0], [0, 0.5 * s, 0, 0], [0, 0, 0.5 * s, 0.5 * s], [0, 0, 0, 1]]},
        ],
        "lights": [{"type": "directional", "direction": [0.3, 0.2, -1], "irradiance": [1, 2, 3]}],
        "bake": {"resolution": 64, "bounces": 0},
    }


def test_antileak_moves_floor_samples_out_of_the_box(tmp_path):
    scene = scene_from_dict(floor_with_box(), tmp_path)
    u = unwrap(scene.vertices, scene.faces, resolution=64)
    before = sample_geometry(scene.vertices, scene.faces, scene.corner_normals, scene.tex_uv,
                             u.uv, u.faces, u.atlas_size)
    samples = rasterize(scene, u, Tracer(scene.vertices, scene.faces), progress=False)
    floor = samples.face < 2
    p0, p = before.position[floor], samples.position[floor]
    reach = before.texel_size[floor]
    wall_distance = 0.5 - np.abs(p0[:, :2]).max(axis=1)        # > 0: under the box
    near_wall = (wall_distance > 0) & (wall_distance < reach * 0.99)
    assert near_wall.sum() > 0 and samples.extra["antileak_moved"] >= near_wall.sum()
    # those within a texel of the box's walls now lie just outside the box, on the floor
    assert (np.abs(p[near_wall, :2]).max(axis=1) > 0.5).all()
    np.testing.assert_allclose(p[near_wall, 2], 0.0, atol=1e-3)
    np.testing.assert_allclose(p[near_wall], p0[near_wall], atol=reach.max() * 1.01)
    # samples out in the open do not move
    far = wall_distance < -reach
    np.testing.assert_array_equal(p[far], p0[far])
    assert np.isfinite(samples.position).all() and np.isfinite(samples.basis).all()


def test_degenerate_and_coincident_faces_bake_without_nan(tmp_path):
    from jaxlm.baker.bake import bake_scene

    d = floor_with_box()
    d["meshes"].append(dict(d["meshes"][0]))                     # a coincident floor
    obj = tmp_path / "degenerate.obj"
    obj.write_text("v 0 0 1\nv 1 0 1\nv 2 0 1\nv 0 0 2\nf 1 2 3\nf 1 1 4\n")  # zero-area faces
    d["meshes"].append({"path": "degenerate.obj"})
    scene = scene_from_dict(d, tmp_path)
    result = bake_scene(scene, progress=False, log=None)
    assert np.isfinite(result.texels).all()
    assert np.isfinite(result.samples.normal).all()
    np.testing.assert_allclose(np.linalg.norm(result.samples.normal, axis=1), 1.0, atol=1e-9)
    lit = result.texels[:, 9:12].max(axis=1) > 0
    assert lit.mean() > 0.5


@pytest.mark.parametrize("scale", [1e-3, 1e4])
def test_scene_scale_changes_nothing(tmp_path, scale):
    from jaxlm.baker.bake import bake_scene

    unit = bake_scene(scene_from_dict(floor_with_box(1.0), tmp_path), progress=False, log=None)
    scaled_scene = scene_from_dict(floor_with_box(scale), tmp_path)
    scaled = bake_scene(scaled_scene, progress=False, log=None)
    again = bake_scene(scaled_scene, progress=False, log=None)
    assert np.isfinite(scaled.texels).all()
    assert scaled.texels.tobytes() == again.texels.tobytes()
    # a directional light's irradiance does not depend on scale: same texels, same atlas
    np.testing.assert_array_equal(scaled.samples.texel_xy, unit.samples.texel_xy)
    close = np.isclose(scaled.texels, unit.texels, rtol=1e-4, atol=1e-5).all(axis=1)
    assert close.mean() > 0.99
    # sampled effects too: sky and one bounce, same seed -> same bytes, all finite
    d = floor_with_box(scale)
    d["lights"].append({"type": "sky", "radiance": [0.5, 0.5, 0.5]})
    d["bake"].update(bounces=1, samples=4, resolution=32, denoise=False)
    gi = scene_from_dict(d, tmp_path)
    first, second = (bake_scene(gi, progress=False, log=None) for _ in range(2))
    assert np.isfinite(first.texels).all() and first.texels[:, 6:15].max() > 0
    assert first.texels.tobytes() == second.texels.tobytes()


def test_resolution_too_small_for_the_charts_is_an_error():
    from jaxlm.contracts.errors import JaxlmError

    scene = builtin_scene("cornell")
    with pytest.raises(JaxlmError, match="too many charts"):
        unwrap(scene.vertices, scene.faces, resolution=4)


def test_texels_per_unit_sets_density():
    scene = with_settings(builtin_scene("cornell"), texels_per_unit=8.0)
    u = unwrap(scene.vertices, scene.faces, texels_per_unit=8.0)
    w, h = u.atlas_size
    assert w % 4 == 0 and h % 4 == 0 and u.texels_per_unit == 8.0
    assert u.uv.max() <= 1


@pytest.mark.parametrize("shape", ["box", "tetrahedron", "cornell"])
def test_coverage_grows_with_resolution(tmp_path, shape):
    """The density search finds a useful pack at every size (it once fell back to its minimum
    density: a box at 32² got 6 samples, against 165 at 24²)."""
    import trimesh

    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.scene import load_scene

    if shape == "cornell":
        scene = builtin_scene("cornell")
    else:
        mesh = trimesh.creation.box() if shape == "box" else trimesh.creation.cone(1.0, 1.0, sections=3)
        mesh.export(tmp_path / "mesh.obj")
        scene = load_scene(tmp_path / "mesh.obj")
    counts = {r: len(bake_scene(with_settings(scene, resolution=r, samples=1, denoise=False),
                                progress=False, log=None).texels) for r in (12, 16, 24, 32, 48, 64)}
    sizes = sorted(counts)
    assert all(counts[r] >= 0.05 * r * r for r in sizes), counts
    # Block alignment makes small atlases step unevenly; never by more than a fifth down.
    assert all(counts[b] >= 0.8 * counts[a] for a, b in zip(sizes, sizes[1:])), counts
    assert counts[64] >= 4 * counts[16], counts


def test_useless_coverage_is_an_error(monkeypatch):
    from jaxlm.baker import bake as bake_module
    from jaxlm.contracts.errors import JaxlmError

    monkeypatch.setattr(bake_module, "MIN_COVERAGE", 0.99)
    with pytest.raises(JaxlmError, match="covers only"):
        bake_module.bake_scene(with_settings(builtin_scene("cornell"), resolution=32, samples=1),
                               progress=False, log=None)
