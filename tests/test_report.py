"""jaxlm.report and `jaxlm report`, on the hand-built box and OUT folder of synthetic_baked."""

from __future__ import annotations

import base64
import io
import json
import re

import numpy as np
import pytest
from PIL import Image

import jaxlm.report as REP
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import map_columns
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import save_npz, write_json
from jaxlm.contracts.optimized import Optimized
from synthetic_baked import quantized_groups, synthetic_baked, write_optimized

OPTIONS = {"camera": None, "size": (64, 64)}


@pytest.fixture(scope="module")
def arrays() -> dict:
    """The box as baked.npz members, recorded as the built-in cornell (so its camera is used)."""
    return {**synthetic_baked(), "scene_name": np.array("cornell")}


@pytest.fixture(scope="module")
def baked(arrays) -> Baked:
    return Baked.from_arrays(arrays)


@pytest.fixture()
def out(arrays, tmp_path):
    """OUT with optimized.npz, the DDS files, report.json naming ../baked.npz (relative)."""
    save_npz(tmp_path / "baked.npz", arrays)
    out = tmp_path / "out"
    group = quantized_groups(arrays["texels"], 0.05)
    decoded = write_optimized(out, arrays, group)
    write_json(out / "report.json", {
        "N": len(group), "M": int(group.max()) + 1, "reduction": 1 - (group.max() + 1) / len(group),
        "baked": "baked.npz", "bytes": {"before": 1234, "after": 567},
        "timings": {"merge": 0.5, "blocks": 1.25}, "atlas_size": [12, 4], "empty": {},
        "textures": {"hq_b0": {"rmsle": 0.01, "max_rel_error": 0.02},
                     "lq_dom": {"rmsle": 0.03, "max_rel_error": 0.04}},
    })
    return out, group, decoded


def images(page: str) -> list[np.ndarray]:
    return [np.asarray(Image.open(io.BytesIO(base64.b64decode(data))))
            for data in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)]


def test_page_is_self_contained_with_numbers_histograms_and_renders(baked, out, tmp_path):
    out_dir, group, _ = out
    html_path = tmp_path / "report.html"
    used = REP.write_report(out_dir, html_path, **OPTIONS)
    assert used == tmp_path / "baked.npz"          # found through report.json, relative to OUT/..
    page = html_path.read_text()
    # Self-contained: every image is inline, no other resource is referenced.
    assert page.count("<img") == 7 and not re.search(r'(src|href)="(?!data:)', page)
    for text in ("reduction", "hq_b0", "lq_dom", "max_rel_error", "blocks", "1.25", f"{len(group)}"):
        assert text in page
    pictures = images(page)
    assert len(pictures) == 7 and all(p.ndim == 3 for p in pictures)
    before, after, merged, changed = pictures[3:]
    assert before.shape == (64, 64, 3) and (before != after).any()
    for diff in (merged, changed):
        assert (diff[..., 0] >= before[..., 0]).all() and (diff != before).any()
    assert "<td>atlas_size</td><td>[12, 4]</td>" in page   # short lists sit in the numbers table
    assert "<h3>empty</h3>" not in page


def test_decoded_errors_measure_the_dds_against_the_original(baked, out):
    out_dir, group, decoded = out
    errors = REP.decoded_errors(baked, Optimized.load(out_dir))
    assert set(errors) == {f"{c}_{m}" for c in ("hq", "lq") for m in ("dom", "b0", "b1", "b2")}
    original = baked.texels[:, map_columns("hq", "b1")].astype(np.float64)
    expected = np.abs(np.log2(decoded["hq_b1"].astype(np.float64) + 1)
                      - np.log2(np.maximum(original, 0) + 1)).max(axis=1)
    np.testing.assert_allclose(errors["hq_b1"], expected, rtol=1e-6)
    merged = np.bincount(group)[group] > 1
    assert errors["hq_b0"][merged].mean() > errors["hq_b0"][~merged].mean()


def test_unmerged_output_has_only_quantization_error(arrays, baked, tmp_path):
    write_optimized(tmp_path, arrays, np.arange(len(baked), dtype=np.int32))
    errors = REP.decoded_errors(baked, Optimized.load(tmp_path))
    # 10-bit mode-11 endpoints step by 2^-5 relative at most: < 0.045 in log2 units.
    assert max(float(e.max()) for e in errors.values()) < 0.045


def test_without_baked_the_page_says_so(out, tmp_path):
    out_dir, _, _ = out
    report = json.loads((out_dir / "report.json").read_text())
    del report["baked"]
    write_json(out_dir / "report.json", report)
    html_path = tmp_path / "r.html"
    assert REP.write_report(out_dir, html_path, **OPTIONS) is None
    page = html_path.read_text()
    assert "No baked.npz given" in page and page.count("<img") == 1


def test_explicit_baked_overrides_report_json(baked, out, tmp_path):
    out_dir, _, _ = out
    other = tmp_path / "elsewhere.npz"
    baked.save(other)
    assert REP.write_report(out_dir, tmp_path / "r.html", other, **OPTIONS) == other


def test_bad_input_is_one_clear_error_and_writes_nothing(arrays, out, tmp_path):
    out_dir, _, _ = out
    html_path = tmp_path / "r.html"
    with pytest.raises(JaxlmError, match="no such file"):
        REP.write_report(tmp_path / "nothing", html_path, **OPTIONS)
    small = {k: (v[:10] if k in ("texels", "texel_xy", "position", "normal", "basis") else v)
             for k, v in arrays.items()}
    save_npz(tmp_path / "small.npz", small)
    with pytest.raises(JaxlmError, match="'group' has .* rows, the texels 10"):
        REP.write_report(out_dir, html_path, tmp_path / "small.npz", **OPTIONS)
    # A baked atlas of another size than the indirection's: the output is not this bake's.
    wider = {**arrays, "atlas_size": arrays["atlas_size"] + np.array([4, 0], np.int32)}
    save_npz(tmp_path / "wider.npz", wider)
    with pytest.raises(JaxlmError, match="indirection.dds is 84x56, the baked atlas .* is 88x56"):
        REP.write_report(out_dir, html_path, tmp_path / "wider.npz", **OPTIONS)
    blob = (out_dir / "indirection.dds").read_bytes()
    (out_dir / "indirection.dds").unlink()
    with pytest.raises(JaxlmError, match="indirection.dds: unreadable"):
        REP.write_report(out_dir, html_path, **OPTIONS)
    (out_dir / "indirection.dds").write_bytes(blob)
    (out_dir / "report.json").write_text("{not json")
    with pytest.raises(JaxlmError, match="report.json: unreadable"):
        REP.write_report(out_dir, html_path, **OPTIONS)
    assert not html_path.exists()


def test_page_leads_with_the_resident_bytes(tmp_path):
    """A real (tiny) optimize output: the headline gives both residency cases against identity."""
    from jaxlm.pipeline import optimize

    baked = Baked.from_arrays(synthetic_baked(chart=8, pad=1))
    optimized = optimize(baked, layout="sorted", progress=False, fallback=False)
    page = REP.build_report(optimized, baked, **OPTIONS)
    b = optimized.report["bytes"]
    assert f"{b['total_both']} bytes with hq+lq resident ({b['total_vs_identity_both']:.1%} of identity)" in page
    assert f"{b['total_one']} with one config ({b['total_vs_identity_one']:.1%})" in page


def test_page_shows_the_choice_and_the_worst_map():
    """layout auto (a budget, one eps: few candidates): a row per candidate, the chosen one named,
    and the per-map balance line."""
    from jaxlm.pipeline import balance_summary, optimize

    baked = Baked.from_arrays(synthetic_baked(chart=8, pad=1))
    optimized = optimize(baked, progress=False, eps=0.04, budget=10 ** 9)
    page = REP.build_report(optimized, None, **OPTIONS)
    choice = optimized.report["choice"]
    assert f"Choice: {choice['chosen']} (least shaded error within the budget" in page
    assert all(f"<td>{c['name']}</td>" in page for c in choice["candidates"])
    assert f"<b>Per map:</b> {balance_summary(optimized.report)}" in page


def test_cli(out, tmp_path, monkeypatch):
    from jaxlm import cli

    monkeypatch.setattr(cli, "SUBCOMMANDS", ("render", "report"))
    out_dir, _, _ = out
    html_path = tmp_path / "r.html"
    assert cli.main(["report", str(out_dir), "-o", str(html_path), "--size", "32x24"]) == 0
    assert images(html_path.read_text())[3].shape == (24, 32, 3)
    bad = tmp_path / "bad.html"
    assert cli.main(["report", str(tmp_path / "none"), "-o", str(bad)]) == 2
    assert cli.main(["report", str(out_dir), "-o", str(bad), "--baked", str(tmp_path / "no.npz")]) == 2
    assert not bad.exists()


def test_group_size_shares():
    group = np.array([0, 1, 1, 2, 2, 2, 3, 3, 3, 3, 5])   # sizes 1, 2, 3, 4, 1 (4 is unused)
    labels, shares = REP.group_size_shares(group)
    assert labels == ["1", "2–3", "4–7"]
    np.testing.assert_allclose(shares, 100 * np.array([2, 5, 4]) / 11)


def test_the_bake_noise_section_shows_each_map_or_says_it_is_absent(arrays):
    from jaxlm.contracts.baked import NOISE_MAPS

    noise = np.tile(np.array([0.031, 0.12, 0.009, 0.04, 0.25], np.float32), (len(NOISE_MAPS), 1))
    noise[5:] = np.nan                                   # lq's sampled light: none measured
    page = REP.noise_section(Baked.from_arrays({**arrays, "noise": noise}))
    assert "<td>hq.dom</td><td>3.10%</td><td>12.00%</td><td>0.90%</td><td>4.00%</td><td>25%</td>" in page
    assert "<td>lq.b2</td><td>–</td><td>–</td><td>–</td><td>–</td><td>–</td>" in page
    assert "records no noise estimate" in REP.noise_section(Baked.from_arrays(arrays))
