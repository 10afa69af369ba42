"""jaxlm.baker.scene, .builtin, .normals: the scene JSON, its validation (one clear error,
nothing written), `cornell`, the mesh normals."""

import json

import numpy as np
import pytest

from jaxlm.baker.builtin import cornell_dict
from jaxlm.baker.normals import corner_normals, face_normals
from jaxlm.baker.scene import builtin_scene, load_scene, scene_from_dict, with_settings
from jaxlm.cli import main
from jaxlm.contracts.errors import JaxlmError

QUAD_OBJ = """mtllib quad.mtl
usemtl red
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
f 1 2 3
f 1 3 4
"""
QUAD_MTL = "newmtl red\nKd 0.5 0.25 0.125\n"
SUN = {"type": "directional", "direction": [0, 0, -1], "irradiance": [1, 1, 1]}


def write_scene(tmp_path, scene: dict | str, obj: str = QUAD_OBJ) -> str:
    (tmp_path / "quad.obj").write_text(obj)
    (tmp_path / "quad.mtl").write_text(QUAD_MTL)
    path = tmp_path / "scene.json"
    path.write_text(scene if isinstance(scene, str) else json.dumps(scene))
    return str(path)


def test_cornell_is_mitsubas_layout_plus_an_lq_point_light():
    scene = builtin_scene("cornell")
    # 5 walls x 2 + 2 cubes x 12 + the lamp's 2 triangles
    assert scene.faces.shape == (36, 3)
    normals, area = face_normals(scene.vertices, scene.faces)
    lamp = scene.face_light == 0
    assert lamp.sum() == 2
    np.testing.assert_allclose(normals[lamp], [[0, -1, 0]] * 2, atol=1e-12)
    np.testing.assert_allclose(area[lamp].sum(), 4 * 0.23 * 0.19)
    np.testing.assert_allclose(scene.vertices[scene.faces[lamp]].reshape(-1, 3)[:, 1], 0.99)
    floor = normals[:2]
    np.testing.assert_allclose(floor, [[0, 1, 0]] * 2, atol=1e-12)
    np.testing.assert_allclose(scene.vertices[scene.faces[:2]].reshape(-1, 3)[:, 1], -1.0)
    rect, lq_point = scene.lights
    assert rect.type == "rect" and rect.configs == ("hq", "lq")
    np.testing.assert_allclose(rect.color, [18.387, 13.9873, 6.75357])
    assert lq_point.type == "point" and lq_point.configs == ("lq",)
    # box and walls stay flat-shaded: corner normals are the face normals
    np.testing.assert_allclose(scene.corner_normals, np.repeat(normals[:, None], 3, axis=1), atol=1e-12)
    # the small box sits on the floor: its lowest corner at y = -1
    small_box = scene.vertices[scene.faces[10:22]].reshape(-1, 3)
    np.testing.assert_allclose(small_box[:, 1].min(), -1.0, atol=1e-9)
    assert json.loads(scene.source_json)["bake"]["resolution"] == 256


def test_mesh_file_transform_and_material_albedo(tmp_path):
    t = [[2, 0, 0, 1], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]
    path = write_scene(tmp_path, {"meshes": [{"path": "quad.obj", "transform": t}], "lights": [SUN]})
    scene = load_scene(path)
    np.testing.assert_allclose(scene.vertices.min(axis=0), [1, 0, 0])
    np.testing.assert_allclose(scene.vertices.max(axis=0), [3, 2, 0])
    np.testing.assert_allclose(scene.albedo, [[0.5, 0.25, 0.125]] * 2, atol=1 / 255)
    assert scene.lights[0].configs == ("hq", "lq")
    # an explicit albedo wins; a file without a material gets 0.8
    explicit = load_scene(write_scene(tmp_path, {"meshes": [{"path": "quad.obj", "albedo": [0.1, 0.2, 0.3]}]}))
    np.testing.assert_allclose(explicit.albedo, [[0.1, 0.2, 0.3]] * 2)
    bare = load_scene(write_scene(tmp_path, {"meshes": [{"path": "quad.obj"}]}, QUAD_OBJ.replace("mtllib quad.mtl\n", "")))
    np.testing.assert_allclose(bare.albedo, 0.8)


def test_negative_determinant_keeps_normals_outward(tmp_path):
    mirror = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]
    box = scene_from_dict({"meshes": [{"shape": "cube", "transform": mirror}]}, tmp_path)
    normals, _ = face_normals(box.vertices, box.faces)
    centres = box.vertices[box.faces].mean(axis=1)
    assert (np.einsum("fx,fx->f", normals, centres) > 0).all()


def test_bare_mesh_file_gets_a_default_sun(tmp_path):
    write_scene(tmp_path, {})
    scene = load_scene(tmp_path / "quad.obj")
    assert [l.type for l in scene.lights] == ["directional"]


def test_builtin_scenes_are_named_and_files_are_not(tmp_path):
    cornell = load_scene("cornell")
    assert cornell.name == "cornell" and builtin_scene("cornell").name == "cornell"
    assert with_settings(cornell, resolution=64).name == "cornell"
    # The same scene read from a file (or a bare mesh) is a file scene: no name.
    assert scene_from_dict(cornell_dict(), tmp_path).name == ""
    assert load_scene(write_scene(tmp_path, cornell_dict())).name == ""
    assert load_scene(tmp_path / "quad.obj").name == ""


def test_normals_of_degenerate_faces_are_zero_or_plus_z_never_nan():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], np.float64)
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 0, 0]])         # a triangle, a line, a point
    normals, area = face_normals(vertices, faces)
    np.testing.assert_array_equal(normals, [[0, 0, 1], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(area, [0.5, 0.0, 0.0])
    corners = corner_normals(vertices, faces, None)
    assert np.isfinite(corners).all()
    np.testing.assert_allclose(np.linalg.norm(corners, axis=2), 1.0)
    # File normals that are zero or NaN fall back to the computed ones.
    given = np.array([[0, 0, 0], [np.nan, 0, 0], [0, 0, 2], [0, 0, 1]], np.float64)
    np.testing.assert_array_equal(corner_normals(vertices, faces, given)[0],
                                  [corners[0, 0], corners[0, 1], [0, 0, 1]])


def test_with_settings_overrides_and_validates():
    scene = with_settings(builtin_scene("cornell"), resolution=64, samples=8)
    assert scene.settings.resolution == 64 and scene.settings.samples == 8
    assert json.loads(scene.source_json)["bake"]["samples"] == 8
    dense = with_settings(scene, texels_per_unit=10.0)
    assert dense.settings.resolution is None and dense.settings.texels_per_unit == 10.0
    with pytest.raises(JaxlmError, match="resolution"):
        with_settings(scene, resolution=0)


def test_file_vertex_normals_are_used(tmp_path):
    obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0.6 0.8\nvn 0 0 1\nvn 0 0 1\nf 1//1 2//2 3//3\n"
    scene = load_scene(write_scene(tmp_path, {"meshes": [{"path": "quad.obj"}]}, obj))
    np.testing.assert_allclose(scene.corner_normals[0, 0], [0, 0.6, 0.8])


BAD_SCENES = [
    ({"meshes": [{"path": "missing.obj"}]}, "mesh file not found"),
    ('{"meshes": [{"path": "quad.obj"}],\n "lights": [}', "malformed JSON at line 2, column"),
    ({"meshes": [{"path": "quad.obj"}], "lights": [SUN, {"type": "spot"}]},
     "lights[1].type: unknown light type 'spot'"),
    ('{"meshes": [{"path": "quad.obj", "transform": [[NaN,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}',
     "meshes[0].transform: holds NaN"),
    ({"meshes": [{"path": "quad.obj"}], "lights": [{"type": "sky", "radiance": [1, -1, 1]}]},
     "lights[0].radiance: must not be negative"),
    ({"meshes": [{"path": "quad.obj"}], "lights": [{"type": "point", "position": [0, 0, 1], "intensity": [-1, 0, 0]}]},
     "lights[0].intensity: must not be negative"),
    ({"meshes": [{"path": "empty.obj"}]}, "has no faces"),
    ({"meshes": [{"path": "quad.obj"}], "bake": {"resolution": 0}}, "bake.resolution: must be at least 8"),
    ({"meshes": [{"path": "quad.obj"}], "bake": {"resolution": 64, "smaples": 3}}, "bake.smaples: unknown key"),
    ({"meshes": [{"path": "quad.obj", "colour": [1, 1, 1]}]}, "meshes[0].colour: unknown key"),
    ({"meshes": [{"path": "quad.obj"}], "lights": [dict(SUN, configs=["mq"])]}, "lights[0].configs"),
    ({"meshes": [{"path": "quad.obj"}], "lights": [{"type": "directional", "direction": [0, 0, 0], "irradiance": [1, 1, 1]}]},
     "lights[0].direction: must not be the zero vector"),
    ({"meshes": []}, "meshes: expected a non-empty list"),
    ({"meshes": [{"path": "quad.obj", "albedo": [1.5, 0, 0]}]}, "meshes[0].albedo: must lie in [0, 1]"),
]


@pytest.mark.parametrize("scene,message", BAD_SCENES, ids=[m for _, m in BAD_SCENES])
def test_bad_scene_is_one_clear_error_and_writes_nothing(tmp_path, capsys, scene, message):
    (tmp_path / "empty.obj").write_text("v 0 0 0\nv 1 0 0\n")
    path = write_scene(tmp_path, scene)
    out = tmp_path / "baked.npz"
    code = main(["bake", path, "-o", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("jaxlm bake: error: ")
    assert message in err
    assert not out.exists() and not list(tmp_path.glob(".baked.npz*"))


def test_unknown_scene_name_is_an_error(tmp_path, capsys):
    assert main(["bake", "cornel", "-o", str(tmp_path / "b.npz"), "--quiet"]) == 2
    assert "built-in scenes: cornell" in capsys.readouterr().err
