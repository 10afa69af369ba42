"""Malformed inputs of every kind for every command that reads them: one error line
`jaxlm CMD: error: ...`, exit 2, nothing written, every file there intact (`jaxlm verify`
instead reports the problems of a damaged OUT and exits 1). Impossible options likewise.

In-process (jaxlm.cli.main): the inputs are rejected before any real work.
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest

from robustness_helpers import (assert_intact, assert_no_crash, assert_ok_or_one_error, assert_one_error, assert_verify_reports,
                                run_cli, snapshot)

RNG = np.random.default_rng(20261217)


def npz_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def changed(**changes):
    """A baked variant: the real arrays with some members replaced (None: removed)."""
    def make(arrays: dict) -> bytes:
        arrays = dict(arrays)
        for key, value in changes.items():
            if value is None:
                arrays.pop(key)
            else:
                arrays[key] = value(arrays) if callable(value) else value
        return npz_bytes(arrays)
    return make


def with_row(key, row, value, dtype=None):
    def change(arrays):
        a = np.array(arrays[key], dtype=dtype or arrays[key].dtype)
        a[row] = value
        return a
    return change


def random_members(arrays: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for key in arrays:
            z.writestr(f"{key}.npy", RNG.bytes(256))
    return buf.getvalue()


def npy_header_only(arrays: dict) -> bytes:
    """texels.npy declares a (2**40, 30) float32 array and holds 64 bytes of it."""
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (1099511627776, 30), }"
    header += " " * (118 - len(header)) + "\n"
    blob = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + bytes(64)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("texels.npy", blob)
        for key in ("texel_xy", "atlas_size"):
            a = io.BytesIO()
            np.save(a, arrays[key])
            z.writestr(f"{key}.npy", a.getvalue())
    return buf.getvalue()


def flipped_bytes(arrays: dict) -> bytes:
    data = bytearray(npz_bytes(arrays))
    for i in range(len(data) // 3, len(data) // 3 + 64):
        data[i] ^= 0xFF
    return bytes(data)


def pickled(arrays: dict) -> bytes:
    arrays = dict(arrays)
    arrays["texels"] = np.array([{"a": 1}] * len(arrays["texels"]), dtype=object)
    buf = io.BytesIO()
    np.savez(buf, **arrays)      # object arrays need allow_pickle to read back
    return buf.getvalue()


N = 555   # the session bake's texels
BAKED_VARIANTS = {
    "random-members": random_members,
    "truncated-half": lambda a: npz_bytes(a)[: len(npz_bytes(a)) // 2],
    "truncated-tail": lambda a: npz_bytes(a)[:-200],
    "flipped-bytes": flipped_bytes,
    "not-a-zip": lambda a: b"this is not an npz file\n" * 20,
    "empty-file": lambda a: b"",
    "pickled-object-array": pickled,
    "huge-declared-shape": npy_header_only,
    "missing-texels": changed(texels=None),
    "missing-texel_xy": changed(texel_xy=None),
    "missing-atlas_size": changed(atlas_size=None),
    "texels-29-channels": changed(texels=lambda a: a["texels"][:, :29]),
    "texels-1d": changed(texels=lambda a: a["texels"].reshape(-1)),
    "texels-3d": changed(texels=lambda a: a["texels"][:, :, None]),
    "texels-float64": changed(texels=lambda a: a["texels"].astype(np.float64)),
    "texels-int32": changed(texels=lambda a: a["texels"].astype(np.int32)),
    "texels-strings": changed(texels=lambda a: a["texels"].astype(str)),
    "texels-nan": changed(texels=with_row("texels", (7, 3), np.nan)),
    "texels-inf": changed(texels=with_row("texels", (9, 10), np.inf)),
    "texels-minus-inf": changed(texels=with_row("texels", (N - 1, 29), -np.inf)),
    "texel_xy-out-of-bounds": changed(texel_xy=with_row("texel_xy", (3, 0), 32)),
    "texel_xy-negative": changed(texel_xy=with_row("texel_xy", (4, 1), -1)),
    "texel_xy-float": changed(texel_xy=lambda a: a["texel_xy"].astype(np.float32) + 0.5),
    "texel_xy-huge": changed(texel_xy=with_row("texel_xy", (5, 0), 2 ** 40, np.int64)),
    "texel_xy-3-columns": changed(texel_xy=lambda a: np.pad(a["texel_xy"], ((0, 0), (0, 1)))),
    "texel_xy-fewer-rows": changed(texel_xy=lambda a: a["texel_xy"][:-1]),
    "atlas_size-0": changed(atlas_size=np.array([0, 0], np.int32)),
    "atlas_size-2**31": changed(atlas_size=np.array([2 ** 31, 2 ** 31], np.int64)),
    "atlas_size-negative": changed(atlas_size=np.array([-32, 32], np.int32)),
    "atlas_size-float": changed(atlas_size=np.array([32.5, 32.0])),
    "atlas_size-3-values": changed(atlas_size=np.array([32, 32, 32], np.int32)),
    "atlas_size-scalar": changed(atlas_size=np.int32(32)),
    "channels-wrong": changed(channels=lambda a: a["channels"][::-1]),
    "scene_json-not-a-string": changed(scene_json=np.arange(3)),
    "position-nan": changed(position=with_row("position", (2, 1), np.nan)),
    "normal-wrong-shape": changed(normal=lambda a: a["normal"][:, :2]),
    "basis-wrong-rows": changed(basis=lambda a: a["basis"][:10]),
    "mesh_faces-out-of-range": changed(mesh_faces=with_row("mesh_faces", (0, 0), 10 ** 6)),
    "mesh_faces-negative": changed(mesh_faces=with_row("mesh_faces", (1, 2), -5)),
    "mesh_vertices-inf": changed(mesh_vertices=with_row("mesh_vertices", (0, 0), np.inf)),
    "mesh_uv-wrong-rows": changed(mesh_uv=lambda a: a["mesh_uv"][:-1]),
}


def command_line(command: str, bad: str, good_baked: str) -> list[str]:
    """`jaxlm COMMAND` reading the baked.npz `bad` (OUT is the good 'out')."""
    return {
        "merge": ["merge", bad, "-o", "merged.npz"],
        "optimize": ["optimize", bad, "-o", "result", "-q"],
        "render": ["render", bad, "-o", "view.png", "--size", "16x16"],
        "render-optimized": ["render", bad, "--optimized", "out", "-o", "view.png", "--size", "16x16"],
        "verify": ["verify", bad, "out"],
        "report": ["report", "out", "--baked", bad, "-o", "page.html", "--size", "16x16"],
    }[command]


@pytest.mark.parametrize("variant", sorted(BAKED_VARIANTS))
@pytest.mark.parametrize("command", ["merge", "optimize", "render", "render-optimized", "verify", "report"])
def test_malformed_baked_npz_is_one_error(capsys, work, cornell, command, variant):
    (work / "bad.npz").write_bytes(BAKED_VARIANTS[variant](cornell.arrays))
    cornell.copy_out(work / "out")
    before = snapshot(work)
    res = run_cli(capsys, *command_line(command, "bad.npz", str(cornell.baked)))
    assert_one_error(res, command.split("-")[0], "bad.npz")
    assert_intact(before, work)


@pytest.mark.parametrize("command", ["merge", "optimize", "render", "verify", "report"])
@pytest.mark.parametrize("what", ["missing", "folder"])
def test_missing_or_folder_baked_is_one_error(capsys, work, cornell, command, what):
    cornell.copy_out(work / "out")
    if what == "folder":
        (work / "bad.npz").mkdir()
    before = snapshot(work)
    res = run_cli(capsys, *command_line(command, "bad.npz", str(cornell.baked)))
    assert_one_error(res, command, "bad.npz")
    assert_intact(before, work)


# ----------------------------------------------------------------------------- OUT folders
def rewrite_npz(key, value):
    def change(out: Path):
        with np.load(out / "optimized.npz") as f:
            data = {k: f[k] for k in f.files}
        if value is None:
            data.pop(key)
        else:
            data[key] = value(data) if callable(value) else value
        (out / "optimized.npz").write_bytes(npz_bytes(data))
    return change


def rewrite_report(change_report):
    def change(out: Path):
        report = json.loads((out / "report.json").read_text())
        report = change_report(report)
        (out / "report.json").write_text(report if isinstance(report, str) else json.dumps(report))
    return change


def set_key(key, value):
    def change(report):
        report[key] = value
        return report
    return change


def write_file(name, data):
    def change(out: Path):
        path = out / name
        if data is None:
            path.unlink()
        else:
            path.write_bytes(data(path.read_bytes()) if callable(data) else data)
    return change


def dds_size(width, height):
    def change(blob):
        blob = bytearray(blob)
        struct.pack_into("<2I", blob, 12, height, width)
        return bytes(blob)
    return change


def group_row(row, value, dtype=None):
    def change(d):
        g = np.array(d["group"], dtype=dtype or d["group"].dtype)
        g[row] = value
        return g
    return change


DEEP_JSON = "[" * 100_000 + "]" * 100_000
# variant -> the change of OUT
OUT_VARIANTS = {
    "npz-random-bytes": write_file("optimized.npz", lambda b: RNG.bytes(len(b))),
    "npz-truncated": write_file("optimized.npz", lambda b: b[: len(b) // 2]),
    "npz-missing-group": rewrite_npz("group", None),
    "npz-missing-remap_xy": rewrite_npz("remap_xy", None),
    "group-negative": rewrite_npz("group", group_row(0, -1)),
    "group-very-negative": rewrite_npz("group", group_row(5, -(2 ** 31))),
    "group-past-merged": (rewrite_npz("group", lambda d: np.where(np.arange(len(d["group"])) == 3,
                                                                    len(d["merged"]), d["group"]).astype(np.int32))),
    "group-float": rewrite_npz("group", lambda d: d["group"].astype(np.float32)),
    "group-2d": rewrite_npz("group", lambda d: d["group"][:, None]),
    "remap-negative": (rewrite_npz("remap_xy", lambda d: np.where(np.arange(len(d["remap_xy"]))[:, None] == 2,
                                                                  -4, d["remap_xy"]).astype(np.int32))),
    "remap-outside": rewrite_npz("remap_xy", lambda d: (d["remap_xy"] + d["atlas_size"]).astype(np.int32)),
    "atlas_size-0": rewrite_npz("atlas_size", np.array([0, 0], np.int32)),
    "atlas_size-2**31": rewrite_npz("atlas_size", np.array([2 ** 31, 2 ** 31], np.int64)),
    "merged-nan": (rewrite_npz("merged", lambda d: np.where(np.arange(len(d["merged"]))[:, None] == 1,
                                                            np.float32(np.nan), d["merged"]).astype(np.float32))),
    "merged-wrong-width": rewrite_npz("merged", lambda d: d["merged"][:, :12]),
    "npz-eps-string": rewrite_npz("eps", np.array("0.01")),
    "npz-eps-nan": rewrite_npz("eps", np.float64(np.nan)),
    "report-not-json": write_file("report.json", b"{\"N\": 555,"),
    "report-empty": write_file("report.json", b""),
    "report-missing": write_file("report.json", None),
    "report-a-list": write_file("report.json", b"[1, 2, 3]\n"),
    "report-a-string": write_file("report.json", b"\"hello\"\n"),
    "report-100000-deep": write_file("report.json", DEEP_JSON.encode()),
    "report-binary": write_file("report.json", bytes(range(256)) * 4),
    "report-eps-string": rewrite_report(set_key("eps", "0.01")),
    "report-N-string": rewrite_report(set_key("N", "555")),
    "report-textures-list": rewrite_report(set_key("textures", [])),
    "report-texture-a-string": rewrite_report(lambda r: {**r, "textures": {**r["textures"], "hq_b0": "x"}}),
    "report-bytes-null": rewrite_report(set_key("bytes", None)),
    "report-times-string": rewrite_report(set_key("times_s", "fast")),
    "dds-truncated": write_file("hq_b0.dds", lambda b: b[:100]),
    "dds-empty": write_file("lq_b1.dds", b""),
    "dds-random": write_file("hq_dom.dds", lambda b: RNG.bytes(len(b))),
    "dds-missing": write_file("lq_dom.dds", None),
    "dds-claims-65536-square": write_file("hq_b2.dds", dds_size(65536, 65536)),
    "dds-claims-4096-square": write_file("hq_b1.dds", dds_size(4096, 4096)),
    "dds-a-folder": lambda out: ((out / "hq_dir.dds").unlink(), (out / "hq_dir.dds").mkdir()),
}


# report.json figures that render does not read and report only shows: a reader may take them
# (or refuse them in one line); `jaxlm verify` must still report them, except the timings it
# does not check.
CONTENT_ONLY = {"report-eps-string", "report-N-string", "report-textures-list", "report-texture-a-string",
                "report-bytes-null", "report-times-string"}
NOT_VERIFIED = {"report-times-string"}


def damaged_out(work: Path, cornell, variant: str) -> None:
    cornell.copy_baked(work / "b.npz")
    cornell.copy_out(work / "out")
    OUT_VARIANTS[variant](work / "out")


@pytest.mark.parametrize("variant", sorted(OUT_VARIANTS))
def test_verify_reports_a_damaged_out(capsys, work, cornell, variant):
    damaged_out(work, cornell, variant)
    before = snapshot(work)
    res = run_cli(capsys, "verify", "b.npz", "out")
    if variant in NOT_VERIFIED:
        assert_no_crash(res)
    else:
        assert_verify_reports(res)
    assert_intact(before, work)


@pytest.mark.parametrize("variant", sorted(OUT_VARIANTS))
def test_render_of_a_damaged_out_is_one_error(capsys, work, cornell, variant):
    damaged_out(work, cornell, variant)
    before = snapshot(work)
    res = run_cli(capsys, "render", "b.npz", "--optimized", "out", "-o", "view.png", "--size", "16x16")
    if variant not in CONTENT_ONLY:
        assert_one_error(res, "render")
        assert_intact(before, work)
    else:
        assert_ok_or_one_error(res, "render")
        assert_intact(before, work, new_ok=["view.png"] if res.code == 0 else [])


# a report that gets written takes matplotlib 5-15 s: the variants it may accept run as slow
@pytest.mark.parametrize("variant", [pytest.param(v, marks=pytest.mark.slow) if v in CONTENT_ONLY else v
                                     for v in sorted(OUT_VARIANTS)])
def test_report_of_a_damaged_out_is_one_error(capsys, work, cornell, variant):
    damaged_out(work, cornell, variant)
    before = snapshot(work)
    res = run_cli(capsys, "report", "out", "--baked", "b.npz", "-o", "page.html", "--size", "16x16")
    if variant not in CONTENT_ONLY:
        assert_one_error(res, "report")
        assert_intact(before, work)
    else:
        assert_ok_or_one_error(res, "report")
        assert_intact(before, work, new_ok=["page.html"] if res.code == 0 else [])


@pytest.mark.parametrize("command", ["render", "report"])
@pytest.mark.parametrize("what", ["missing", "a-file", "empty-folder"])
def test_a_missing_out_is_one_error(capsys, work, cornell, command, what):
    cornell.copy_baked(work / "b.npz")
    if what == "a-file":
        (work / "out").write_text("not a folder\n")
    elif what == "empty-folder":
        (work / "out").mkdir()
    before = snapshot(work)
    args = (["render", "b.npz", "--optimized", "out", "-o", "view.png", "--size", "16x16"] if command == "render"
            else ["report", "out", "-o", "page.html", "--size", "16x16"])
    assert_one_error(run_cli(capsys, *args), command, "out")
    assert_intact(before, work)


def test_report_whose_recorded_baked_is_gone_or_damaged(capsys, work, cornell):
    """report.json records the baked.npz path; a damaged file there is one error."""
    cornell.copy_baked(work / "b.npz")
    cornell.copy_out(work / "out")
    report = json.loads((work / "out" / "report.json").read_text())
    report["baked"] = str(work / "b.npz")
    (work / "out" / "report.json").write_text(json.dumps(report))
    (work / "b.npz").write_bytes(b"garbage")
    before = snapshot(work)
    assert_one_error(run_cli(capsys, "report", "out", "-o", "page.html", "--size", "16x16"), "report", "b.npz")
    assert_intact(before, work)


# ----------------------------------------------------------------------------- scenes and meshes
_QUADS = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
CUBE = "\n".join([f"v {x} {y} {z}" for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
                 + [f"f {a} {b} {c}\nf {a} {c} {d}" for a, b, c, d in _QUADS]) + "\n"
SUN = [{"type": "directional", "direction": [0, -1, 0], "irradiance": [1, 1, 1]}]


def scene(meshes=None, lights=None, **extra) -> bytes:
    return json.dumps({"meshes": meshes if meshes is not None else [{"path": "cube.obj"}],
                       "lights": lights if lights is not None else SUN, **extra}).encode()


SCENE_VARIANTS = {
    # name -> {file: bytes}; the first file is the one baked
    "garbage-obj": {"g.obj": RNG.bytes(4096)},
    "text-garbage-obj": {"g.obj": b"hello world\nv 1 2\nf 1 2 3 4 5 6\nvt x y\nusemtl \x00\n"},
    "empty-obj": {"g.obj": b""},
    "obj-only-vertices": {"g.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\n"},
    "obj-faces-past-vertices": {"g.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n"},
    "obj-nan-vertex": {"g.obj": b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"},
    "obj-inf-vertex": {"g.obj": b"v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"},
    "obj-degenerate": {"g.obj": b"v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n"},
    "garbage-ply": {"g.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999\n" + RNG.bytes(512)},
    "garbage-glb": {"g.glb": b"glTF" + RNG.bytes(1024)},
    "garbage-stl": {"g.stl": RNG.bytes(2048)},
    "unknown-extension": {"g.xyz": CUBE.encode()},
    "json-100000-deep-list": {"s.json": DEEP_JSON.encode()},
    "json-100000-deep-dict": {"s.json": ('{"a":' * 100_000 + "1" + "}" * 100_000).encode()},
    "json-deep-inside-bake": {"s.json": scene(bake={"resolution": json.loads("[" * 50 + "]" * 50)}),
                              "cube.obj": CUBE.encode()},
    "json-syntax-error": {"s.json": b'{"meshes": [}'},
    "json-empty": {"s.json": b""},
    "json-binary": {"s.json": RNG.bytes(300)},
    "json-a-list": {"s.json": b"[]"},
    "json-no-meshes": {"s.json": json.dumps({"lights": SUN}).encode()},
    "json-meshes-empty": {"s.json": scene(meshes=[])},
    "json-mesh-file-missing": {"s.json": scene(meshes=[{"path": "nowhere.obj"}])},
    "json-mesh-file-garbage": {"s.json": scene(meshes=[{"path": "g.obj"}]), "g.obj": RNG.bytes(999)},
    "json-mesh-path-a-folder": {"s.json": scene(meshes=[{"path": "."}])},
    "json-mesh-path-a-number": {"s.json": scene(meshes=[{"path": 7}])},
    "json-unknown-shape": {"s.json": scene(meshes=[{"shape": "teapot"}])},
    "json-transform-3x3": {"s.json": scene(meshes=[{"path": "cube.obj", "transform": np.eye(3).tolist()}]),
                           "cube.obj": CUBE.encode()},
    "json-transform-zero": {"s.json": scene(meshes=[{"path": "cube.obj", "transform": np.zeros((4, 4)).tolist()}]),
                            "cube.obj": CUBE.encode()},
    "json-transform-nan": {"s.json": scene(meshes=[{"path": "cube.obj", "transform": [[float("nan")] * 4] * 4}]),
                           "cube.obj": CUBE.encode()},
    "json-transform-1e300": {"s.json": scene(meshes=[{"path": "cube.obj", "transform": (np.eye(4) * 1e300).tolist()}]),
                             "cube.obj": CUBE.encode()},
    "json-albedo-string": {"s.json": scene(meshes=[{"path": "cube.obj", "albedo": "red"}]), "cube.obj": CUBE.encode()},
    "json-unknown-light": {"s.json": scene(lights=[{"type": "laser"}]), "cube.obj": CUBE.encode()},
    "json-light-zero-direction": {"s.json": scene(lights=[{"type": "directional", "direction": [0, 0, 0],
                                                           "irradiance": [1, 1, 1]}]), "cube.obj": CUBE.encode()},
    "json-light-nan-irradiance": {"s.json": scene(lights=[{"type": "directional", "direction": [0, -1, 0],
                                                           "irradiance": [float("nan"), 1, 1]}]),
                                  "cube.obj": CUBE.encode()},
    "json-light-negative-intensity": {"s.json": scene(lights=[{"type": "point", "position": [0, 3, 0],
                                                               "intensity": [-1, -1, -1]}]), "cube.obj": CUBE.encode()},
    "json-light-unknown-config": {"s.json": scene(lights=[{**SUN[0], "configs": ["mq"]}]), "cube.obj": CUBE.encode()},
    "json-lights-a-dict": {"s.json": scene(lights={"type": "sky"}), "cube.obj": CUBE.encode()},
    "json-resolution-string": {"s.json": scene(bake={"resolution": "32"}), "cube.obj": CUBE.encode()},
    "json-resolution-2**31": {"s.json": scene(bake={"resolution": 2 ** 31}), "cube.obj": CUBE.encode()},
    "json-samples-negative": {"s.json": scene(bake={"samples": -4}), "cube.obj": CUBE.encode()},
    "json-seed-float": {"s.json": scene(bake={"seed": 0.5}), "cube.obj": CUBE.encode()},
    "json-bake-a-list": {"s.json": scene(bake=[32]), "cube.obj": CUBE.encode()},
    "json-unknown-bake-key": {"s.json": scene(bake={"resolutoin": 32}), "cube.obj": CUBE.encode()},
}


@pytest.mark.parametrize("variant", sorted(SCENE_VARIANTS))
def test_malformed_scene_or_mesh_is_one_error(capsys, work, variant):
    files = SCENE_VARIANTS[variant]
    for name, data in files.items():
        (work / name).write_bytes(data)
    first = next(iter(files))
    before = snapshot(work)
    size = [] if "resolution" in variant else ["--resolution", "16"]
    res = run_cli(capsys, "bake", first, "-o", "baked.npz", *size, "--samples", "1", "--quiet")
    assert_one_error(res, "bake")
    assert_intact(before, work)


def test_the_good_scene_of_those_variants_bakes(capsys, work):
    """The control: the variants above fail for their own defect, not for the scene."""
    (work / "cube.obj").write_text(CUBE)
    (work / "s.json").write_bytes(scene())
    res = run_cli(capsys, "bake", "s.json", "-o", "baked.npz", "--resolution", "16", "--samples", "1", "--quiet")
    assert res.code == 0, res


@pytest.mark.parametrize("scene_arg", ["cornel", "", "missing.json", "folder", "missing.obj"])
def test_unknown_scene_is_one_error(capsys, work, scene_arg):
    (work / "folder").mkdir()
    before = snapshot(work)
    res = run_cli(capsys, "bake", scene_arg, "-o", "baked.npz", "--resolution", "16", "--quiet")
    assert_one_error(res, "bake")
    assert_intact(before, work)


# ----------------------------------------------------------------------------- options
@pytest.mark.parametrize("options, needle", [
    (["--seed", "-1"], "seed"), (["--seed", str(2 ** 70)], "seed"), (["--seed", str(2 ** 32)], "seed"),
    (["--eps", "nan"], "eps"), (["--eps", "inf"], "eps"), (["--abs-tol", "inf"], "abs"),
    (["--abs-tol", "nan"], "abs"), (["--max-cluster-size", "0"], "max_cluster_size"),
    (["--max-cluster-size", "-5"], "max_cluster_size"), (["--num-processes", "0"], "process"),
    (["--process-id", "3"], "process"), (["--process-id", "-1"], "process"),
])
def test_impossible_merge_options_are_one_error(capsys, work, cornell, options, needle):
    cornell.copy_baked(work / "b.npz")
    before = snapshot(work)
    res = run_cli(capsys, "merge", "b.npz", "-o", "m.npz", *options)
    assert_one_error(res, "merge", needle)
    assert_intact(before, work)


@pytest.mark.parametrize("options, needle", [
    (["--seed", "-1"], "seed"), (["--seed", str(2 ** 70)], "seed"), (["--eps", "nan"], "eps"),
    (["--eps=-inf"], "eps"), (["--abs-tol", "nan"], "abs"),
])
def test_impossible_optimize_options_are_one_error(capsys, work, cornell, options, needle):
    cornell.copy_baked(work / "b.npz")
    before = snapshot(work)
    res = run_cli(capsys, "optimize", "b.npz", "-o", "out", "-q", *options)
    assert_one_error(res, "optimize", needle)
    assert_intact(before, work)


@pytest.mark.parametrize("options", [
    ["--seed", "-1"], ["--resolution", str(2 ** 31)], ["--resolution", "-32"], ["--texels-per-unit", "nan"],
    ["--texels-per-unit", "inf"], ["--texels-per-unit", "0"], ["--texels-per-unit", "-3"],
    ["--texels-per-unit", "1e30"], ["--samples", "-1"], ["--threads", "-1"], ["--noise-target", "inf"],
])
def test_impossible_bake_options_are_one_error(capsys, work, options):
    before = snapshot(work)
    res = run_cli(capsys, "bake", "cornell", "-o", "baked.npz", "--quiet",
                  *(["--resolution", "16"] if "--resolution" not in options and "--texels-per-unit" not in options
                    else []), *options)
    assert_one_error(res, "bake")
    assert_intact(before, work)


@pytest.mark.parametrize("options", [["--samples", str(2 ** 40)], ["--bounces", str(2 ** 31)]])
def test_absurd_bake_budgets_are_one_error_not_a_crash_or_a_hang(work, options):
    """A subprocess with a time limit: accepted, these would run out of memory or run for
    ever (the bake of a 16x16 atlas takes well under a second)."""
    import subprocess

    from robustness_helpers import run_jaxlm
    before = snapshot(work)
    try:
        res = run_jaxlm("bake", "cornell", "-o", "baked.npz", "--resolution", "16", "--quiet", *options,
                        cwd=work, timeout=30)
    except subprocess.TimeoutExpired:
        pytest.fail(f"jaxlm bake {' '.join(options)} still ran after 30 s (a 16x16 bake takes < 1 s)")
    assert_one_error(res, "bake")
    assert_intact(before, work)


def test_bake_seed_2_70_is_accepted_or_one_error(capsys, work):
    before = snapshot(work)
    res = run_cli(capsys, "bake", "cornell", "-o", "baked.npz", "--resolution", "16", "--samples", "1",
                  "--quiet", "--seed", str(2 ** 70))
    assert_ok_or_one_error(res, "bake")
    assert_intact(before, work, new_ok=["baked.npz"] if res.code == 0 else [])


@pytest.mark.parametrize("options, needle", [
    (["--threads", "0"], "threads"), (["--threads", "-2"], "threads"), (["--size", "0x0"], "size"),
    (["--size", "100000x4"], "size"), (["--size", "axb"], "size"), (["--size", "16"], "size"),
    (["--camera", "1,2"], "camera"), (["--camera", "nan,0,0,0,0,0"], "camera"),
    (["--camera", "0,0,0,0,0,0"], "camera"), (["--camera", "0,0,5,0,0,0,0"], "camera"),
    (["--camera", "0,0,5,0,0,0,180"], "camera"), (["--diff"], "--optimized"),
    (["--optimized", "out", "--diff", "--diff-mode", "error", "--diff-tol", "-1"], "tol"),
    (["--optimized", "out", "--diff", "--diff-mode", "error", "--diff-tol", "nan"], "tol"),
])
def test_impossible_render_options_are_one_error(capsys, work, cornell, options, needle):
    cornell.copy_baked(work / "b.npz")
    cornell.copy_out(work / "out")
    before = snapshot(work)
    res = run_cli(capsys, "render", "b.npz", "-o", "view.png", *(["--size", "16x16"] if "--size" not in options
                                                               else []), *options)
    assert_one_error(res, "render", needle)
    assert_intact(before, work)


@pytest.mark.parametrize("options, needle", [
    (["--diff-tol", "-1"], "tol"), (["--diff-tol", "nan"], "tol"), (["--size", "0x0"], "size"),
    (["--camera", "x"], "camera"), (["--camera", "0,0,0,0,0,0"], "camera"),
])
def test_impossible_report_options_are_one_error(capsys, work, cornell, options, needle):
    cornell.copy_baked(work / "b.npz")
    cornell.copy_out(work / "out")
    before = snapshot(work)
    res = run_cli(capsys, "report", "out", "--baked", "b.npz", "-o", "page.html",
                  *(["--size", "16x16"] if "--size" not in options else []), *options)
    assert_one_error(res, "report", needle)
    assert_intact(before, work)
