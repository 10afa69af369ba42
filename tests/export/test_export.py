"""jaxlm.exporting and `jaxlm export`: the GLB's mesh, textures and JAXLM_lightmap extension,
the Khronos validator's verdict, and bad input (one error, nothing written)."""

from __future__ import annotations

import numpy as np
import pytest

import jaxlm.exporting as E
from jaxlm.cli import main
from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import TEXTURES
from jaxlm.contracts.dds import indirection_bytes
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.optimized import Optimized
from synthetic_baked import quantized_groups, synthetic_baked, write_optimized


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """(baked.npz path, OUT folder) of the synthetic box, a packed OUT of constant BC6H blocks."""
    folder = tmp_path_factory.mktemp("box")
    arrays = synthetic_baked(chart=12, pad=2)
    Baked.from_arrays(arrays).save(folder / "baked.npz")
    write_optimized(folder / "out", arrays, quantized_groups(arrays["texels"], 0.05))
    return folder / "baked.npz", folder / "out"


def needs_validator():
    if E.find_validator() is None:
        pytest.skip("node or the npm gltf-validator is missing (scripts/setup.sh installs them)")


def accessor(document, binary, index) -> np.ndarray:
    a = document["accessors"][index]
    dtype = {5126: np.float32, 5125: np.uint32}[a["componentType"]]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[a["type"]]
    return np.frombuffer(E.buffer_view_bytes(document, binary, a["bufferView"]), dtype).reshape(a["count"], width)


def exported(box, tmp_path, **options):
    baked_path, out = box
    path = tmp_path / "level.glb"
    result = E.export(Baked.load(baked_path), Optimized.load(out), path, with_identity=False, **options)
    return result, *E.read_glb(path.read_bytes())


def test_glb_holds_the_mesh_with_lightmap_uvs_and_outs_bytes_unchanged(box, tmp_path):
    baked_path, out = box
    baked = Baked.load(baked_path)
    result, document, binary = exported(box, tmp_path, validate="never")
    assert result.size == (tmp_path / "level.glb").stat().st_size and result.layouts == ("unknown",)
    primitives = document["meshes"][0]["primitives"]
    attributes = primitives[0]["attributes"]
    assert np.array_equal(accessor(document, binary, attributes["TEXCOORD_1"]), baked.mesh_uv)
    assert np.array_equal(accessor(document, binary, attributes["POSITION"]), baked.mesh_vertices)
    normals = accessor(document, binary, attributes["NORMAL"])
    assert np.allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-6)
    faces = np.concatenate([accessor(document, binary, p["indices"]).reshape(-1, 3) for p in primitives])
    assert sorted(map(tuple, faces)) == sorted(map(tuple, baked.mesh_faces))   # every face once
    ext = document["extensions"][E.EXTENSION]
    assert ext["atlasSize"] == baked.atlas_size.tolist() and ext["texCoord"] == 1
    (layout,) = ext["layouts"]

    def image(texture):
        source = document["textures"][texture]["extensions"][E.DDS_EXTENSION]["source"]
        assert document["images"][source]["mimeType"] == "image/vnd-ms.dds"
        return E.buffer_view_bytes(document, binary, document["images"][source]["bufferView"])

    for name in TEXTURES:
        config, map_name = name.split("_")
        assert image(layout["maps"][config][map_name]) == (out / f"{name}.dds").read_bytes()
    # The indirection as jaxlm writes it (the synthetic OUT's own header flags differ).
    assert image(layout["indirection"]) == indirection_bytes(Optimized.load(out).indirection)
    assert layout["sampling"] == "jaxlmSampleIndirect" and layout["directionDecode"]["hq"] == [2.0, -1.0]


def test_float_texels_are_the_atlas_planes_render_samples(box, tmp_path):
    baked = Baked.load(box[0])
    _, document, binary = exported(box, tmp_path, validate="never", include_float=True)
    info = document["extensions"][E.EXTENSION]["float"]
    w, h = baked.atlas_size
    planes = np.frombuffer(E.buffer_view_bytes(document, binary, info["bufferView"]), "<f4").reshape(10, h, w, 3)
    atlas = baked.texels[fill_index(baked.texel_xy, baked.atlas_size)]
    for k, name in enumerate(info["textures"]):
        assert np.array_equal(planes[k], atlas[..., 3 * k:3 * k + 3]) and name == TEXTURES[k]


def test_the_khronos_validator_accepts_the_glb(box, tmp_path):
    needs_validator()
    result, _, _ = exported(box, tmp_path, validate="always", include_float=True)
    assert result.validation.errors == 0
    # What it cannot check it says: the two extensions are not known to it.
    assert any("UNSUPPORTED_EXTENSION" in m and "MSFT_texture_dds" in m for m in result.validation.messages)


def test_a_glb_the_validator_rejects_fails_and_is_not_written(box, tmp_path, monkeypatch, capsys):
    needs_validator()
    real = E.glb_bytes

    def broken(*args, **kwargs):   # an accessor that reads past its buffer view
        document, binary = E.read_glb(real(*args, **kwargs))
        document["accessors"][0]["count"] *= 4
        builder = E.GlbBuilder("broken")
        builder.document = document
        builder._chunks, builder._length = [binary], len(binary)
        return builder.glb()

    monkeypatch.setattr(E, "glb_bytes", broken)
    with pytest.raises(JaxlmError, match=r"validator rejects the GLB \(4 errors\): ACCESSOR_TOO_LONG"):
        exported(box, tmp_path, validate="auto")
    assert list(tmp_path.iterdir()) == []
    baked_path, out = box      # the command: exit 2, one line, nothing written
    assert main(["export", str(baked_path), str(out), "-o", str(tmp_path / "a.glb"), "--no-identity"]) == 2
    assert "ACCESSOR_TOO_LONG" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


def test_validate_always_without_the_validator_is_one_error(box, tmp_path, monkeypatch):
    monkeypatch.setattr(E, "find_validator", lambda: None)
    monkeypatch.setattr(E.validate, "find_validator", lambda: None)
    with pytest.raises(JaxlmError, match="not installed"):
        exported(box, tmp_path, validate="always")
    assert list(tmp_path.iterdir()) == []


def test_cli_writes_the_glb(box, tmp_path, capsys):
    baked_path, out = box
    assert main(["export", str(baked_path), str(out), "-o", str(tmp_path / "a.glb"), "--no-identity"]) == 0
    assert "wrote" in capsys.readouterr().out
    document, _ = E.read_glb((tmp_path / "a.glb").read_bytes())
    assert E.EXTENSION in document["extensionsUsed"]


@pytest.mark.parametrize("damage", ["missing map", "other baked", "not identity"])
def test_bad_input_is_one_error_and_no_output(box, tmp_path, capsys, damage):
    baked_path, out = box
    broken = tmp_path / "out"
    write_optimized(broken, synthetic_baked(chart=12, pad=2), quantized_groups(synthetic_baked(chart=12, pad=2)["texels"], 0.05))
    args = [str(baked_path), str(broken)]
    if damage == "missing map":
        (broken / "hq_b0.dds").unlink()
    elif damage == "other baked":
        other = tmp_path / "other.npz"
        Baked.from_arrays(synthetic_baked(chart=8, pad=2)).save(other)
        args[0] = str(other)
    else:
        args += ["--identity", str(out)]       # a packed OUT given as the identity one
    for command in ("export", "view"):
        target = tmp_path / ("a.glb" if command == "export" else "v")
        assert main([command, *args, "-o", str(target)]) == 2
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and "error" in error, error
        assert not target.exists()


def test_cli_refuses_to_overwrite_an_input(box, capsys):
    baked_path, out = box
    assert main(["export", str(baked_path), str(out), "-o", str(baked_path)]) == 2
    assert "would overwrite the input" in capsys.readouterr().err
