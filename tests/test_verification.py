"""`jaxlm verify` passes a fresh OUT and catches every kind of tampering."""

from __future__ import annotations

import json
import shutil
import struct

import numpy as np
import pytest

from jaxlm.cli import main
from jaxlm.contracts.files import save_npz
from jaxlm.verification import verify

from test_pipeline import small_baked


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    root = tmp_path_factory.mktemp("verify")
    baked = root / "baked.npz"
    save_npz(baked, small_baked(800, seed=2))
    out = root / "out"
    # the per-texel layout: these tests take its indirection apart (the default, auto, may ship identity)
    assert main(["optimize", str(baked), "-o", str(out), "--layout", "optimized", "-q"]) == 0
    return baked, out


@pytest.fixture
def copy(fresh, tmp_path):
    baked, out = fresh
    shutil.copytree(out, tmp_path / "out")
    return baked, tmp_path / "out"


def _rewrite_npz(out, change):
    with np.load(out / "optimized.npz") as f:
        data = {k: f[k] for k in f.files}
    change(data)
    save_npz(out / "optimized.npz", data)


def test_fresh_output_is_valid(fresh, capsys):
    baked, out = fresh
    assert verify(baked, out) == []
    assert main(["verify", str(baked), str(out)]) == 0
    assert "valid" in capsys.readouterr().out


def _move_one_texel(d):
    xy = d["remap_xy"]
    xy[7] = xy[7] + np.array([1, 0]) if xy[7, 0] + 1 < d["atlas_size"][0] else xy[7] - np.array([1, 0])


def _swap_groups(d):
    g = d["group"]
    a, b = np.flatnonzero(g == g[0])[0], np.flatnonzero(g != g[0])[0]
    g[a], g[b] = g[b], g[a]


def _shift_merged(d):
    d["merged"][0] = d["merged"][0] * 1.5 + 1


@pytest.mark.parametrize("change, message", [
    (_move_one_texel, "remap_xy"),
    (lambda d: d["remap_xy"].__setitem__((0, 0), 10_000), "outside"),
    (lambda d: d.__setitem__("remap_xy", np.zeros_like(d["remap_xy"])), "remap_xy"),
    (_swap_groups, "merge rule"),
    (_shift_merged, "merge rule"),
    (lambda d: d.pop("group"), "missing key 'group'"),
    (lambda d: d.__setitem__("atlas_size", d["atlas_size"] + 1), "multiple of 4"),
])
def test_catches_tampered_npz(copy, capsys, change, message):
    baked, out = copy
    _rewrite_npz(out, change)
    problems = verify(baked, out)
    assert problems and any(message in p for p in problems), problems
    assert main(["verify", str(baked), str(out)]) == 1
    assert message in capsys.readouterr().err


def test_catches_corrupt_dds_payload(copy):
    baked, out = copy
    path = out / "hq_b1.dds"
    data = bytearray(path.read_bytes())
    data[148 + 16 * 5:148 + 16 * 40] = bytes(16 * 35)    # 35 blocks zeroed
    path.write_bytes(bytes(data))
    problems = verify(baked, out)
    assert any("hq_b1.dds" in p and "rmsle" in p for p in problems), problems


def test_catches_truncated_and_missing_dds(copy):
    baked, out = copy
    (out / "lq_dom.dds").write_bytes((out / "lq_dom.dds").read_bytes()[:200])
    (out / "hq_dir.dds").unlink()
    problems = verify(baked, out)
    assert any("lq_dom.dds" in p for p in problems) and any("hq_dir.dds" in p for p in problems), problems


def test_catches_wrong_format(copy):
    baked, out = copy
    path = out / "lq_b2.dds"
    data = bytearray(path.read_bytes())
    data[128:132] = (96).to_bytes(4, "little")           # claims signed BC6H
    path.write_bytes(bytes(data))
    assert any("lq_b2.dds" in p and "format" in p for p in verify(baked, out))


def test_catches_report_that_lies(copy):
    baked, out = copy
    report = json.loads((out / "report.json").read_text())
    report["textures"]["hq_dom"]["rmsle"] *= 0.5
    report["M"] += 1
    (out / "report.json").write_text(json.dumps(report))
    problems = verify(baked, out)
    assert any("hq_dom.dds: rmsle" in p for p in problems) and any("N, M" in p for p in problems), problems


def test_wrong_baked_file(copy, tmp_path):
    _, out = copy
    other = tmp_path / "other.npz"
    save_npz(other, small_baked(640, seed=5))
    assert verify(other, out)


def test_missing_or_misfit_indirection_is_one_clear_error(copy, capsys):
    from jaxlm.contracts.errors import JaxlmError

    baked, out = copy
    blob = (out / "indirection.dds").read_bytes()
    (out / "indirection.dds").unlink()
    with pytest.raises(JaxlmError, match="indirection.dds: unreadable"):
        verify(baked, out)
    assert main(["verify", str(baked), str(out)]) == 2
    assert "indirection.dds" in capsys.readouterr().err
    # One row shorter: the header says so and the payload matches it.
    height, width = struct.unpack_from("<2I", blob, 12)
    (out / "indirection.dds").write_bytes(blob[:12] + struct.pack("<I", height - 1) + blob[16:148 + 4 * width * (height - 1)])
    with pytest.raises(JaxlmError, match=f"{width}x{height - 1}, the baked atlas is {width}x{height}"):
        verify(baked, out)


def test_catches_an_indirection_that_points_elsewhere(copy):
    baked, out = copy
    blob = bytearray((out / "indirection.dds").read_bytes())
    x, y = struct.unpack_from("<2H", blob, 148)
    struct.pack_into("<2H", blob, 148, x ^ 1, y)
    (out / "indirection.dds").write_bytes(bytes(blob))
    problems = verify(baked, out)
    assert len(problems) == 1 and "1 pixels differ from the indirection of remap_xy (first at x=0, y=0)" in problems[0]


def test_catches_bytes_that_leave_out_the_indirection(copy):
    baked, out = copy
    report = json.loads((out / "report.json").read_text())
    report["bytes"]["total_one"] -= report["bytes"]["indirection"]
    (out / "report.json").write_text(json.dumps(report))
    assert any("bytes.total_one" in p for p in verify(baked, out))


def test_a_blocks_output_with_a_per_texel_sized_indirection_is_one_clear_error(fresh, tmp_path):
    from jaxlm.contracts.dds import write_indirection
    from jaxlm.contracts.errors import JaxlmError

    baked, _ = fresh
    out = tmp_path / "blocks"
    assert main(["optimize", str(baked), "-o", str(out), "--layout", "blocks", "--no-fallback", "-q"]) == 0
    assert json.loads((out / "report.json").read_text())["layout"] == "blocks"
    assert verify(baked, out) == []
    w, h = small_baked(800, seed=2)["atlas_size"]
    write_indirection(out / "indirection.dds", np.zeros((h, w, 2), np.uint16))
    with pytest.raises(JaxlmError, match=rf"{w}x{h}, the baked atlas is {w}x{h} \(per 4x4 block: "):
        verify(baked, out)
