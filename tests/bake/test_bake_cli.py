"""`jaxlm bake` end to end: the baked.npz contract, EXR maps, atomic output, --help."""

import json

import numpy as np
import pytest

from jaxlm.cli import main
from jaxlm.contracts.channels import CHANNELS
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.files import OUTPUT_MARK

FAST = ["--resolution", "48", "--samples", "4", "--bounces", "1", "--no-denoise", "--quiet"]


@pytest.fixture(scope="module")
def cornell_bake(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cornell")
    out, exr = folder / "baked.npz", folder / "exr"
    assert main(["bake", "cornell", "-o", str(out), "--exr", str(exr), *FAST]) == 0
    return out, exr


def test_cornell_bake_writes_the_contract(cornell_bake):
    out, _ = cornell_bake
    d = Baked.load(out).arrays()
    n = len(d["texels"])
    expect = {
        "texels": (np.float32, (n, 30)), "position": (np.float32, (n, 3)),
        "normal": (np.float32, (n, 3)), "basis": (np.float32, (n, 3, 3)),
        "texel_xy": (np.int32, (n, 2)), "atlas_size": (np.int32, (2,)),
        "mesh_faces": (np.int32, None), "mesh_vertices": (np.float32, None),
        "mesh_uv": (np.float32, None), "mesh_albedo": (np.float32, None),
    }
    for key, (dtype, shape) in expect.items():
        assert d[key].dtype == dtype, key
        if shape:
            assert d[key].shape == shape, key
    assert tuple(d["channels"]) == CHANNELS
    w, h = d["atlas_size"]
    assert (w, h) == (48, 48)
    xy = d["texel_xy"]
    assert (xy >= 0).all() and (xy[:, 0] < w).all() and (xy[:, 1] < h).all()
    assert len(np.unique(xy[:, 1] * w + xy[:, 0])) == n
    np.testing.assert_allclose(np.linalg.norm(d["normal"], axis=1), 1, atol=1e-5)
    np.testing.assert_allclose(np.einsum("nkx,nx->nk", d["basis"], d["normal"]), 0.57735026, atol=1e-5)
    f = len(d["mesh_faces"])
    assert d["mesh_albedo"].shape == (f, 3) and d["mesh_uv"].shape == (len(d["mesh_vertices"]), 2)
    assert d["mesh_uv"].min() >= 0 and d["mesh_uv"].max() <= 1
    assert d["mesh_faces"].max() < len(d["mesh_vertices"])
    # every sample lies on its face, in world space: its texel centre maps back onto it
    face = d["face"]
    tri_uv = d["mesh_uv"][d["mesh_faces"][face]] * (w, h)
    centre = xy + 0.5
    inside = np.zeros(n, bool)
    a, b, c = tri_uv[:, 0], tri_uv[:, 1], tri_uv[:, 2]
    def cross(p, q, r):
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])
    s1, s2, s3 = cross(a, b, centre), cross(b, c, centre), cross(c, a, centre)
    inside = ((s1 >= -1e-4) & (s2 >= -1e-4) & (s3 >= -1e-4)) | ((s1 <= 1e-4) & (s2 <= 1e-4) & (s3 <= 1e-4))
    assert inside.mean() > 0.99                       # the rest are conservative samples
    scene = json.loads(str(d["scene_json"]))
    assert scene["bake"]["resolution"] == 48 and scene["bake"]["samples"] == 4
    assert {l["type"] for l in scene["lights"]} == {"rect", "point"}
    assert (d["mesh_light"] == 0).sum() == 2
    hq, lq = d["texels"][:, :15], d["texels"][:, 15:]
    assert not np.array_equal(hq, lq)                 # the lq-only point light
    assert (hq[:, 6:15] >= 0).all() and hq[:, 6:15].max() > 0


def test_exr_maps_hold_the_texels_in_atlas_layout(cornell_bake):
    import OpenEXR

    out, exr = cornell_bake
    d = Baked.load(out).arrays()
    names = sorted(p.name for p in exr.iterdir())
    assert names == sorted([f"{c}_{m}.exr" for c in ("hq", "lq") for m in ("dir", "dom", "b0", "b1", "b2")]
                           + [OUTPUT_MARK])
    with OpenEXR.File(str(exr / "lq_b1.exr")) as f:
        image = f.channels()["RGB"].pixels
    w, h = d["atlas_size"]
    assert image.shape == (h, w, 3) and image.dtype == np.float32
    x, y = d["texel_xy"].T
    first = CHANNELS.index("lq.b1.r")
    np.testing.assert_array_equal(image[y, x], d["texels"][:, first:first + 3])
    covered = np.zeros((h, w), bool)
    covered[y, x] = True
    # empty texels are dilated copies of covered ones, not black
    assert np.isin(image[~covered].reshape(-1, 3).view("V12"), d["texels"][:, first:first + 3].copy().view("V12")).all()


def test_same_seed_same_bytes(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    args = ["--resolution", "32", "--samples", "2", "--bounces", "1", "--no-denoise", "--quiet", "--seed", "3"]
    assert main(["bake", "cornell", "-o", str(a), *args]) == 0
    assert main(["bake", "cornell", "-o", str(b), *args, "--threads", "1"]) == 0
    assert Baked.load(a).texels.tobytes() == Baked.load(b).texels.tobytes()


def test_interrupted_bake_leaves_no_output(tmp_path, monkeypatch, capsys):
    import jaxlm.baker.bake

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(jaxlm.baker.bake, "compute_lighting", interrupt)
    out = tmp_path / "baked.npz"
    assert main(["bake", "cornell", "-o", str(out), "--exr", str(tmp_path / "exr"), *FAST]) == 130
    assert list(tmp_path.iterdir()) == []
    assert "no output written" in capsys.readouterr().err


def test_failing_write_leaves_no_output(tmp_path, monkeypatch, capsys):
    import jaxlm.baker.io

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(jaxlm.baker.io, "write_exr_maps", broken)
    assert main(["bake", "cornell", "-o", str(tmp_path / "baked.npz"), "--exr", str(tmp_path / "exr"), *FAST]) == 2
    assert capsys.readouterr().err.strip().splitlines() == ["jaxlm bake: error: No space left on device"]
    assert list(tmp_path.iterdir()) == []


def test_help_documents_every_option(capsys):
    with pytest.raises(SystemExit) as e:
        main(["bake", "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    for option in ("--output", "--exr", "--resolution", "--texels-per-unit", "--samples", "--bounces",
                   "--seed", "--denoise", "--no-denoise", "--noise-target", "--threads", "--quiet",
                   "cornell"):
        assert option in text


@pytest.mark.parametrize("args,message", [
    (["--resolution", "0"], "bake.resolution: must be at least 8"),
    (["--resolution", "7"], "bake.resolution: must be at least 8"),
    (["--samples", "0"], "bake.samples: must be positive"),
    (["--bounces", "-1"], "bake.bounces: must be >= 0"),
    (["--threads", "0"], "threads must be at least 1"),
    (["--noise-target", "0"], "bake.noise_target: must be positive"),
    (["--noise-target", "-0.01"], "bake.noise_target: must be positive"),
    (["--noise-target", "nan"], "bake.noise_target: expected a number"),
])
def test_bad_options_are_one_clear_error(tmp_path, capsys, args, message):
    out = tmp_path / "baked.npz"
    assert main(["bake", "cornell", "-o", str(out), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_noise_target_option_samples_adaptively_and_prints_the_spend(tmp_path, capsys):
    out = tmp_path / "baked.npz"
    args = ["--resolution", "32", "--samples", "256", "--bounces", "1", "--no-denoise"]
    assert main(["bake", "cornell", "-o", str(out), *args, "--noise-target", "0.5"]) == 0
    spend = [line for line in capsys.readouterr().out.splitlines()
             if line.startswith("adaptive sampling:")]
    assert len(spend) == 1 and "per texel (cap 256" in spend[0]
    total = int(spend[0].split()[2])
    texels = len(Baked.load(out))
    assert 64 * texels <= total < 256 * texels    # >= MIN_ROUNDS rounds of 16, < the fixed budget
    assert json.loads(Baked.load(out).scene_json)["bake"]["noise_target"] == 0.5


@pytest.mark.slow
def test_monastery_direct_bake(monastery_obj, tmp_path):
    scene = tmp_path / "monastery.json"
    scene.write_text(json.dumps({
        "meshes": [{"path": str(monastery_obj)}],
        "lights": [{"type": "directional", "direction": [-0.4, -1, -0.3], "irradiance": [3, 3, 3]},
                   {"type": "point", "position": [0, 3, 0], "intensity": [100, 100, 100], "configs": ["lq"]}],
        "bake": {"resolution": 1024, "bounces": 0}}))
    out = tmp_path / "baked.npz"
    assert main(["bake", str(scene), "-o", str(out), "--quiet"]) == 0
    d = Baked.load(out).arrays()
    assert tuple(d["atlas_size"]) == (1024, 1024) and len(d["texels"]) > 100_000
    assert d["texels"][:, 9:12].max() > 0
