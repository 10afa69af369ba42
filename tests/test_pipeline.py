"""`jaxlm optimize` end to end on small synthetic bakes: outputs, read-back, errors, bad input."""

from __future__ import annotations

import json

import imagecodecs
import numpy as np
import pytest

from jaxlm.bc import decode_texture
from jaxlm.cli import main
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import TEXTURES, texture_columns
from jaxlm.contracts.files import OUTPUT_MARK, load_npz, save_npz
from jaxlm.contracts.optimized import Optimized
from jaxlm.merging.synthetic import lightmap_texels
from jaxlm.pipeline import LAYOUTS, identity_layout, optimize, round_up4

EXPLICIT = tuple(layout for layout in LAYOUTS if layout != "auto")   # layouts the CLI writes as asked
from jaxlm.verification import check_remap, verify


def small_baked(n: int = 1200, seed: int = 0) -> dict:
    """Lightmap-like texels (with runs of identical shadowed texels) on a raster of charts."""
    texels = lightmap_texels(n, seed=seed, chart_texels=300)
    w = 50
    idx = np.arange(n)
    xy = np.stack([idx % w, idx // w], axis=1).astype(np.int32)
    return {"texels": texels, "texel_xy": xy, "atlas_size": np.array([w + 3, n // w + 2], np.int32)}


@pytest.fixture(scope="module")
def baked_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("baked") / "baked.npz"
    save_npz(path, small_baked())
    return path


@pytest.fixture(scope="module")
def outputs(baked_file, tmp_path_factory):
    """OUT folder per layout, written through the CLI (the layout itself: --no-fallback)."""
    root = tmp_path_factory.mktemp("out")
    outs = {}
    for layout in EXPLICIT:
        out = root / layout
        assert main(["optimize", str(baked_file), "-o", str(out), "--layout", layout, "--no-fallback", "-q"]) == 0
        outs[layout] = out
    return outs


@pytest.mark.parametrize("layout", EXPLICIT)
def test_outputs_are_complete_and_verify(outputs, baked_file, layout):
    out = outputs[layout]
    indirection = [] if layout == "identity" else ["indirection.dds"]
    assert sorted(p.name for p in out.iterdir()) == sorted([f"{t}.dds" for t in TEXTURES] + indirection
                                                           + ["optimized.npz", "report.json", OUTPUT_MARK])
    baked = load_npz(baked_file, {"texels": (None, 30)})
    opt = load_npz(out / "optimized.npz", {"group": (None,), "merged": (None, 30), "remap_xy": (None, 2),
                                            "atlas_size": (2,), "eps": (), "abs_tol": ()})
    n = len(baked["texels"])
    assert opt["group"].dtype == np.int32 and opt["remap_xy"].dtype == np.int32 and opt["group"].shape == (n,)
    w, h = opt["atlas_size"]
    assert w % 4 == 0 and h % 4 == 0
    report = json.loads((out / "report.json").read_text())
    assert report["N"] == n and report["M"] == len(opt["merged"]) and report["layout"] == layout
    assert report["bytes"]["bc"] == 10 * w * h
    assert verify(baked_file, out) == []


@pytest.mark.parametrize("layout", EXPLICIT)
def test_dds_decodes_with_imagecodecs_to_reported_error(outputs, baked_file, layout):
    """Read-back independent of verify: hq_b0 decoded by imagecodecs gives report.json's RMSLE."""
    out = outputs[layout]
    baked = load_npz(baked_file, {"texels": (None, 30)})
    opt = load_npz(out / "optimized.npz", {"remap_xy": (None, 2)})
    report = json.loads((out / "report.json").read_text())
    k = TEXTURES.index("hq_b0")
    image = imagecodecs.dds_decode((out / "hq_b0.dds").read_bytes())[..., :3].astype(np.float64)
    xy = opt["remap_xy"]
    d, x = image[xy[:, 1], xy[:, 0]], baked["texels"][:, 3 * k:3 * k + 3].astype(np.float64)
    rmsle = np.sqrt(np.mean((np.log2(d + 1) - np.log2(np.maximum(x, 0) + 1)) ** 2))
    assert rmsle == pytest.approx(report["textures"]["hq_b0"]["rmsle"], rel=1e-6)


def test_identity_keeps_baked_positions(outputs, baked_file):
    baked = small_baked()
    opt = load_npz(outputs["identity"] / "optimized.npz", {"remap_xy": (None, 2), "group": (None,)})
    np.testing.assert_array_equal(opt["remap_xy"], baked["texel_xy"])
    np.testing.assert_array_equal(opt["group"], np.arange(len(baked["texels"])))
    assert tuple(opt["atlas_size"]) == round_up4(baked["atlas_size"])


def test_identity_dilation_fills_empty_pixels_with_nearest():
    xy = np.array([[0, 0], [5, 0]], np.int32)
    source, size = identity_layout(xy, (6, 1))
    assert size == (8, 4)
    assert source[0].tolist() == [0, 0, 0, 1, 1, 1, 1, 1]


def test_optimized_blocks_hold_each_merged_texel_once(outputs):
    opt = load_npz(outputs["optimized"] / "optimized.npz", {"group": (None,), "merged": (None, 30),
                                                           "remap_xy": (None, 2), "atlas_size": (2,)})
    group, xy, m = opt["group"], opt["remap_xy"], len(opt["merged"])
    assert check_remap(group, xy, m, opt["atlas_size"]) == []
    pixel = xy[:, 1].astype(np.int64) * opt["atlas_size"][0] + xy[:, 0]
    per_group = np.unique(np.stack([group, pixel], 1), axis=0)
    assert len(per_group) == m and len(np.unique(per_group[:, 1])) == m    # a bijection groups <-> pixels
    assert np.array_equal(np.unique(group), np.arange(m))


def test_decoded_values_within_bc_error_of_merged(outputs):
    """Every merged texel decodes (our decoder and imagecodecs alike) close to its value.

    Bound: BC6H mode 11 puts each texel on one of 16 palette points of its block's segment;
    for blocks of similar texels that is within 0.15 in log2(x+1) (max over texels) and
    within 0.01 RMS. Direction maps (BC7) within 0.1 per component (blocks may mix unlit
    texels, direction 0, with unit vectors).
    """
    out = outputs["optimized"]
    opt = load_npz(out / "optimized.npz", {"group": (None,), "merged": (None, 30), "remap_xy": (None, 2)})
    merged, xy, group = opt["merged"], opt["remap_xy"], opt["group"]
    first = np.empty(len(merged), np.int64)
    first[group[::-1]] = np.arange(len(group) - 1, -1, -1)
    pix = xy[first]
    for k, name in enumerate(TEXTURES):
        image = imagecodecs.dds_decode((out / f"{name}.dds").read_bytes())[..., :3]
        d = image[pix[:, 1], pix[:, 0]].astype(np.float64)
        m = merged[:, 3 * k:3 * k + 3].astype(np.float64)
        if name.endswith("_dir"):
            d = d / 255 * 2 - 1 if image.dtype == np.uint8 else d
            assert np.abs(d - m).max() < 0.1, name
        else:
            err = np.log2(d + 1) - np.log2(np.maximum(m, 0) + 1)
            assert np.abs(err).max() < 0.15, name
            assert np.sqrt(np.mean(err ** 2)) < 0.01, name


def test_same_seed_same_bytes(baked_file, tmp_path):
    for name in ("a", "b"):
        assert main(["optimize", str(baked_file), "-o", str(tmp_path / name), "--seed", "3", "-q"]) == 0
    for t in TEXTURES:
        assert (tmp_path / "a" / f"{t}.dds").read_bytes() == (tmp_path / "b" / f"{t}.dds").read_bytes()
    a, b = (np.load(tmp_path / n / "optimized.npz") for n in ("a", "b"))
    assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)


def test_optimized_beats_sorted(outputs):
    err = {lay: json.loads((outputs[lay] / "report.json").read_text())["mean_rmsle_lighting"]
           for lay in ("sorted", "optimized")}
    assert err["optimized"] < err["sorted"]


def _bad_baked(tmp_path, change):
    baked = small_baked(200)
    change(baked)
    path = tmp_path / "bad.npz"
    save_npz(path, baked)
    return path


@pytest.mark.parametrize("change, message", [
    (lambda b: b["texels"].__setitem__((3, 4), np.nan), "NaN or Inf"),
    (lambda b: b["texels"].__setitem__((5, 0), np.inf), "NaN or Inf"),
    (lambda b: b.__setitem__("texels", b["texels"][:, :29]), "shape"),
    (lambda b: b.pop("texel_xy"), "missing key 'texel_xy'"),
    (lambda b: b.__setitem__("texel_xy", b["texel_xy"] + 1000), "outside atlas_size"),
])
def test_bad_input_one_error_line_nothing_written(tmp_path, capsys, change, message):
    path = _bad_baked(tmp_path, change)
    out = tmp_path / "out"
    assert main(["optimize", str(path), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxlm optimize: error:") and message in err[0]
    assert not out.exists() and not any(p.name.startswith(".out") for p in tmp_path.iterdir())


@pytest.mark.parametrize("options, message", [
    (["--eps", "0"], "eps"), (["--eps", "-0.1"], "eps"), (["--eps", "1"], "eps"),
    (["--abs-tol", "-1"], "abs_tol"), (["--eps", "nan"], "eps"),
    (["--budget", "0"], "budget must be a positive"), (["--budget", "-5"], "budget must be a positive"),
    (["--max-error", "nan"], "max error must be"), (["--max-error", "0"], "max error must be"),
    (["--layout", "blocks", "--budget", "1000"], "use layout 'auto'"),
])
def test_impossible_options(tmp_path, capsys, baked_file, options, message):
    out = tmp_path / "out"
    assert main(["optimize", str(baked_file), "-o", str(out), "-q", *options]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()


def test_unreadable_file(tmp_path, capsys):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a zip")
    for path in (bad, tmp_path / "missing.npz"):
        assert main(["optimize", str(path), "-o", str(tmp_path / "out"), "-q"]) == 2
        assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_library_rejects_unknown_layout():
    from jaxlm.contracts.errors import JaxlmError
    with pytest.raises(JaxlmError, match="unknown layout"):
        optimize(Baked(**small_baked(50)), layout="random")


def test_library_optimizes_in_memory_and_saves_what_the_cli_writes(outputs, baked_file, tmp_path):
    """optimize() writes nothing; Optimized.save writes the CLI's bytes; Optimized.load reads them back."""
    optimized = optimize(Baked.load(baked_file), layout="optimized", progress=False, fallback=False)
    assert list(tmp_path.iterdir()) == []
    optimized.save(tmp_path / "out")
    for name in [f"{t}.dds" for t in TEXTURES] + ["indirection.dds", "optimized.npz"]:
        assert (tmp_path / "out" / name).read_bytes() == (outputs["optimized"] / name).read_bytes(), name
    loaded = Optimized.load(tmp_path / "out")
    np.testing.assert_array_equal(loaded.remap_xy, optimized.remap_xy)
    np.testing.assert_array_equal(loaded.textures["hq_b0"].data, optimized.textures["hq_b0"].data)
    np.testing.assert_array_equal(loaded.indirection, optimized.indirection)
    assert loaded.report["bytes"]["bc"] == optimized.report["bytes"]["bc"]


def test_stage_callback_sees_every_stage():
    seen = []
    optimize(Baked(**small_baked(100)), progress=False, on_stage=lambda name, s: seen.append(name))
    assert {"merge", "blocks", "encode", "decode_errors", "shaded_errors"} <= set(seen)


def test_our_decoder_agrees_with_imagecodecs_on_output(outputs):
    """The report's errors (our decoder) and verify's (imagecodecs) see the same texels."""
    from jaxlm.bc import EncodedTexture
    out = outputs["optimized"]
    data = (out / "lq_b1.dds").read_bytes()
    opt = load_npz(out / "optimized.npz", {"atlas_size": (2,)})
    w, h = (int(s) for s in opt["atlas_size"])
    ours = decode_texture(EncodedTexture(np.frombuffer(data[148:], np.uint8), 95, w, h, "lighting"))
    theirs = imagecodecs.dds_decode(data)[..., :3].astype(np.float32)
    np.testing.assert_array_equal(ours, theirs)


# ----------------------------------------------------------------------------- the indirection
@pytest.mark.parametrize("layout", ["optimized", "sorted"])
def test_indirection_sends_every_baked_pixel_to_its_texel(outputs, layout):
    """OUT/indirection.dds read by hand: DX10, R16G16_UINT (35), the baked atlas size; every
    texel's pixel holds its remap_xy, every padding pixel that of a nearest covered pixel."""
    import struct

    baked = small_baked()
    w, h = (int(s) for s in baked["atlas_size"])
    data = (outputs[layout] / "indirection.dds").read_bytes()
    assert data[:4] == b"DDS " and data[84:88] == b"DX10" and struct.unpack_from("<I", data, 128)[0] == 35
    assert struct.unpack_from("<2I", data, 12) == (h, w) and len(data) == 148 + 4 * w * h
    ind = np.frombuffer(data, "<u2", offset=148).reshape(h, w, 2)
    remap = load_npz(outputs[layout] / "optimized.npz", {"remap_xy": (None, 2)})["remap_xy"]
    xy = baked["texel_xy"]
    np.testing.assert_array_equal(ind[xy[:, 1], xy[:, 0]], remap)
    covered = np.zeros((h, w), bool)
    covered[xy[:, 1], xy[:, 0]] = True
    cy, cx = np.nonzero(covered)
    for y, x in np.argwhere(~covered):
        d2 = (cx - x) ** 2 + (cy - y) ** 2
        nearest = d2 == d2.min()
        assert any((ind[y, x] == ind[cy[nearest], cx[nearest]]).all(axis=1)), (x, y)


@pytest.mark.parametrize("layout", EXPLICIT)
def test_bytes_count_the_indirection_in_both_residency_cases(outputs, layout):
    report = json.loads((outputs[layout] / "report.json").read_text())
    b = report["bytes"]
    w, h = small_baked()["atlas_size"]
    iw, ih = round_up4((w, h))
    ind = {"identity": 0, "blocks": 4 * (iw // 4) * (ih // 4)}.get(layout, 4 * w * h)   # R16G16 per texel or block
    assert b["indirection"] == ind
    assert b["total_both"] == b["bc"] + ind and b["total_one"] == b["bc"] // 2 + ind
    assert b["identity_both"] == 10 * iw * ih and b["identity_one"] == 5 * iw * ih
    assert b["total_vs_identity_one"] == pytest.approx(b["total_one"] / b["identity_one"])
    assert b["total_vs_identity_both"] == pytest.approx(b["total_both"] / b["identity_both"])
    if layout == "identity":
        assert b["total_vs_identity_both"] == b["total_vs_identity_one"] == 1.0
    files = [f"{t}.dds" for t in TEXTURES] + ([] if layout == "identity" else ["indirection.dds"])
    assert b["dds_files"] == sum((outputs[layout] / f).stat().st_size for f in files)


def test_cli_summary_names_both_residency_cases(baked_file, tmp_path, capsys):
    assert main(["optimize", str(baked_file), "-o", str(tmp_path / "out")]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith(f"jaxlm optimize: wrote {tmp_path / 'out'}: ")
    assert "hq+lq resident" in last and "with one config" in last and "indirection" in last


def test_a_layout_worse_than_identity_on_bytes_and_error_ships_blocks_where_that_does_not_lose():
    """The box of synthetic_baked, three of its walls flat: smooth charts BC-encode well in
    place, while the sorted layout pays 4 bytes a texel of indirection and mixes neighbours:
    identity beats it on both. The blocks layout shares the flat walls' blocks for fewer
    bytes at identity's error: it is shipped."""
    from synthetic_baked import synthetic_baked

    arrays = synthetic_baked(chart=12, pad=2)
    arrays["texels"][:3 * 144] = arrays["texels"][:3 * 144].mean(axis=0)   # walls 0-2: 144 texels each
    baked = Baked.from_arrays(arrays)
    lines = []
    shipped = optimize(baked, layout="sorted", progress=False, log=lines.append)
    kept = optimize(baked, layout="sorted", progress=False, fallback=False)
    blocks = optimize(baked, layout="blocks", progress=False, fallback=False)
    record = shipped.report["fallback"]
    assert record["layout"] == "sorted" and record["shipped"] == "blocks" == shipped.report["layout"]
    assert record["total_one"] == kept.report["bytes"]["total_one"] > record["identity_one"]
    assert record["mean_rmsle_lighting"] == kept.report["mean_rmsle_lighting"] > record["identity_mean_rmsle_lighting"]
    assert record["candidates"]["blocks"]["total_one"] == blocks.report["bytes"]["total_one"] < record["identity_one"]
    np.testing.assert_array_equal(shipped.indirection, blocks.indirection)
    assert any("loses to identity on both" in line for line in lines)
    assert any("writing the blocks layout instead" in line for line in lines)
    assert kept.report["layout"] == "sorted" and "fallback" not in kept.report


def test_where_blocks_loses_too_the_identity_layout_ships():
    """Noise texels on a full atlas: no two blocks alike, so the blocks layout is identity's
    blocks plus an indirection (more bytes, the same error), and sorted mixes neighbours."""
    arrays = small_baked()
    rng = np.random.default_rng(3)
    arrays["texels"] = np.abs(rng.normal(1.0, 0.5, arrays["texels"].shape)).astype(np.float32)
    baked = Baked.from_arrays(arrays)
    lines = []
    shipped = optimize(baked, layout="sorted", progress=False, log=lines.append)
    record = shipped.report["fallback"]
    assert shipped.report["layout"] == "identity" == record["shipped"] and shipped.indirection is None
    assert record["candidates"]["blocks"]["total_one"] > record["identity_one"]
    assert record["candidates"]["blocks"]["mean_rmsle_lighting"] >= record["identity_mean_rmsle_lighting"]
    assert any("layout blocks loses to identity on both" in line for line in lines)
    assert any("writing the identity layout instead" in line for line in lines)


# --------------------------------------------------------------------------- the choice (layout auto)
def flat_walls_baked() -> Baked:
    """synthetic_baked's box with three flat walls: the blocks layout shares their blocks."""
    from synthetic_baked import synthetic_baked

    arrays = synthetic_baked(chart=12, pad=2)
    arrays["texels"][:3 * 144] = arrays["texels"][:3 * 144].mean(axis=0)   # walls 0-2: 144 texels each
    return Baked.from_arrays(arrays)


@pytest.fixture(scope="module")
def chosen_default():
    lines = []
    return optimize(flat_walls_baked(), progress=False, log=lines.append), lines


def test_default_choice_takes_the_least_error_times_bytes(chosen_default):
    """Flat walls: blocks shares them for fewer one-config bytes at identity's error, so the
    default (one config resident) ships it: the least shaded error x bytes of the encoded
    candidates, all within identity's bytes; every candidate gets a line and the bytes it
    predicted are the bytes it wrote."""
    from jaxlm.pipeline import CHOICE_EPS

    shipped, lines = chosen_default
    choice = shipped.report["choice"]
    cands = {c["name"]: c for c in choice["candidates"]}
    assert len(cands) == 1 + 2 * len(CHOICE_EPS) and choice["resident"] == "one"
    chosen = cands[choice["chosen"]]
    assert shipped.report["layout"] == chosen["layout"] == "blocks" and chosen["chosen"]
    assert chosen["total_one"] == shipped.report["bytes"]["total_one"] < cands["identity"]["total_one"]
    assert choice["limit_bytes"] == cands["identity"]["total_one"]
    encoded = [c for c in cands.values() if c["encoded"]]
    assert len(encoded) >= 2 and all(c["fits"] for c in encoded)
    assert chosen["shaded_dlog2"] * chosen["total_one"] == min(c["shaded_dlog2"] * c["total_one"] for c in encoded)
    assert shipped.report["worst_vs_mean_lighting"] <= choice["bound"]["worst_vs_mean_lighting"]
    assert sum(line.split(": ", 1)[1].startswith("candidate ") for line in lines) == len(cands)
    assert any(f"chose {choice['chosen']}: least shaded error x bytes" in line for line in lines)


def test_default_choice_merges_each_layout_only_as_far_as_its_finest_fitting_eps(chosen_default):
    """The rule takes each layout's finest eps within identity's bytes, found with few merges
    (pipeline._finest_fitting): the finest eps first, then the coarsest, then halving. Per
    layout, every merged eps finer than the encoded one is over the limit, every merged coarser
    one fits, and only the finest fitting is encoded. Flat walls: blocks fits at its finest eps
    (one merge); optimized at none, which its finest and coarsest eps show (two merges). Every
    candidate not merged says why."""
    choice = chosen_default[0].report["choice"]
    for layout, merged_flags in (("blocks", [True, False, False, False]), ("optimized", [True, False, False, True])):
        row = sorted((c for c in choice["candidates"] if c["layout"] == layout), key=lambda c: c["eps"])
        assert [c["merged"] for c in row] == merged_flags
        done = [c for c in row if c["merged"]]
        fitting = [c for c in done if c["fits"]]
        if fitting:
            assert all(not c["fits"] for c in done if c["eps"] < fitting[0]["eps"])
        assert [c["encoded"] for c in row] == [bool(fitting) and c is fitting[0] for c in row]
        assert all(c["total_one"] is None for c in row if not c["merged"])
    lines = chosen_default[1]
    assert sum("not merged (blocks fits at a finer eps)" in line for line in lines) == 3
    assert sum("not merged (optimized is over the byte limit at a coarser eps)" in line for line in lines) == 2


def test_finest_fitting_finds_the_boundary_with_few_merges():
    """pipeline._finest_fitting on bytes that fall with eps: for every boundary, the finest
    fitting eps is found and kept alone, in at most 2 + ceil(log2(len - 1)) merges."""
    from jaxlm.pipeline import Candidate, _finest_fitting

    for n in (1, 2, 3, 4, 7):
        for boundary in range(n + 1):        # candidates boundary.. fit
            merged = []

            def measure(c, keep):
                merged.append(c.eps)
                c.bytes = {"total_one": 10 if c.eps >= boundary else 20}
                c.merge = "kept" if keep and c.bytes["total_one"] <= 15 else None

            row = [Candidate("optimized", float(e)) for e in range(n)]
            _finest_fitting(row, measure, "total_one", 15)
            assert len(merged) == len(set(merged)) <= min(n, 2 + int(np.ceil(np.log2(max(n - 1, 1)))))
            assert [c.merge for c in row] == ["kept" if i == boundary else None for i in range(n)]
            assert (boundary == n) == all(c.bytes is None or c.bytes["total_one"] > 15 for c in row)


@pytest.mark.parametrize("layout", ["identity", "blocks", "optimized"])
def test_predicted_bytes_are_the_written_bytes(layout):
    """packed_bytes (from the merge alone) equals report.json's bytes after encoding."""
    from jaxlm.contracts.stages import Stages
    from jaxlm.pipeline import _merge_stage, packed_bytes

    baked = Baked(**small_baked(300))
    options = dict(eps=0.02, abs_tol=1e-3, method="fast", seed=0, progress=False)
    predicted = packed_bytes(baked, layout, *_merge_stage(baked, Stages("t"), layout=layout, **options))
    report = optimize(baked, layout=layout, fallback=False, **options).report["bytes"]
    assert predicted == {k: v for k, v in report.items() if k in predicted}


def test_a_budget_gets_the_least_error_that_fits_and_none_fitting_is_an_error(chosen_default):
    from jaxlm.contracts.errors import JaxlmError

    baked = flat_walls_baked()
    cands = {c["name"]: c for c in chosen_default[0].report["choice"]["candidates"]}
    both = optimize(baked, progress=False, resident="both", budget=10 ** 9, eps=0.02)
    choice = both.report["choice"]
    assert choice["rule"] == "least shaded error within the budget" and choice["resident"] == "both"
    encoded = [c for c in choice["candidates"] if c["encoded"]]
    assert {c["layout"] for c in encoded} == {"identity", "blocks", "optimized"}
    assert both.report["shaded_dlog2"]["max"] == min(c["shaded_dlog2"] for c in encoded)
    with pytest.raises(JaxlmError, match="no layout fits the budget of 1 bytes.*smallest is") as failed:
        optimize(baked, progress=False, budget=1, eps=0.02)
    smallest = int(str(failed.value).rsplit(" at ", 1)[1].split()[0].replace(",", ""))
    assert smallest < cands["identity"]["total_one"]
    with pytest.raises(JaxlmError, match=f"no layout fits the budget of {smallest - 1:,} bytes"):
        optimize(baked, progress=False, budget=smallest - 1, eps=0.02)
    assert optimize(baked, progress=False, budget=smallest, eps=0.02).report["bytes"]["total_one"] == smallest


def test_max_error_gets_the_fewest_bytes_that_reach_it(chosen_default):
    from jaxlm.contracts.errors import JaxlmError

    baked = flat_walls_baked()
    cands = {c["name"]: c for c in chosen_default[0].report["choice"]["candidates"]}
    loose = optimize(baked, progress=False, max_error=10.0)
    candidates = loose.report["choice"]["candidates"]
    assert all(c["merged"] for c in candidates) and len(candidates) == len(cands)
    fewest = min(c["total_one"] for c in candidates)
    assert loose.report["bytes"]["total_one"] == fewest and loose.report["choice"]["limit_bytes"] is None
    with pytest.raises(JaxlmError, match="reaches a shaded error of 1e-09: the least is"):
        optimize(baked, progress=False, max_error=1e-9, eps=0.04)


def test_identity_estimate_on_every_block_is_the_encoded_report():
    """identity_estimate samples blocks into a smaller atlas and encodes them as _optimize
    does: on all of them it gives the encoded identity's errors (up to the lighting encoder's
    weight scale, the sample's mean); on a quarter of them, errors near those."""
    from jaxlm.contracts.stages import Stages
    from jaxlm.pipeline import identity_estimate

    baked = flat_walls_baked()
    full = optimize(baked, layout="identity", progress=False).report
    every = identity_estimate(baked, Stages("t"), 10 ** 9, seed=0)
    assert every["estimated"]["texels"] == full["N"]
    assert every["bytes"] == {k: v for k, v in full["bytes"].items() if k in every["bytes"]}
    for key in ("mean_rmsle_lighting", "worst_rmsle_lighting"):
        assert every[key] == pytest.approx(full[key], rel=1e-3)
    assert every["shaded_dlog2"]["max"] == pytest.approx(full["shaded_dlog2"]["max"], rel=1e-3)
    quarter = identity_estimate(baked, Stages("t"), every["estimated"]["blocks"] // 4, seed=1)
    assert quarter["estimated"]["blocks"] == every["estimated"]["blocks"] // 4
    assert 0 < quarter["estimated"]["texels"] < full["N"]
    assert quarter["mean_rmsle_lighting"] == pytest.approx(full["mean_rmsle_lighting"], rel=0.5)


def test_the_choice_reads_identitys_estimate_and_encodes_it_only_when_chosen(monkeypatch, chosen_default):
    """Above SAMPLE_BLOCKS identity blocks, the default reads identity's estimate (the record
    and its line say so) and does not encode it when another layout wins; chosen (here: the
    only candidate), it ships encoded in full."""
    import jaxlm.pipeline as pipeline

    baked = flat_walls_baked()
    monkeypatch.setattr(pipeline, "SAMPLE_BLOCKS", 8)
    lines = []
    shipped = optimize(baked, progress=False, log=lines.append)
    cands = {c["name"]: c for c in shipped.report["choice"]["candidates"]}
    identity = next(c for c in cands.values() if c["layout"] == "identity")
    assert identity["estimated"]["blocks"] == 8 and not identity["encoded"] and "shaded_dlog2" in identity
    assert shipped.report["layout"] == chosen_default[0].report["layout"] == "blocks"
    assert any("estimated on 8 of its" in line for line in lines)
    monkeypatch.setattr(pipeline, "CHOICE_LAYOUTS", ())
    alone = optimize(baked, progress=False)
    (record,) = alone.report["choice"]["candidates"]
    assert alone.report["layout"] == "identity" and record["encoded"] and record["estimated"]["blocks"] == 8
    assert "estimated" not in alone.report and alone.report["N"] == len(baked.texels)
    assert alone.report["shaded_dlog2"] == optimize(baked, layout="identity", progress=False).report["shaded_dlog2"]


def test_summary_names_the_worst_map():
    from jaxlm.contracts.channels import LIGHTING
    from jaxlm.pipeline import summarize, worst_map

    textures = {t: {"rmsle": 0.01, "max_rel_err": 0.1} for t in LIGHTING}
    textures["lq_b2"]["rmsle"] = 0.03
    s = summarize(textures)
    assert worst_map(textures) == "lq_b2" and s["worst_rmsle_lighting"] == 0.03
    assert s["mean_rmsle_lighting"] == pytest.approx(0.0125) and s["worst_vs_mean_lighting"] == pytest.approx(2.4)


def test_shaded_error_is_the_renderers_arithmetic(outputs, baked_file):
    """shaded_errors against the runtime's RNM blend and luminance (jaxlm.rendering.shading)
    on the decoded maps at every texel."""
    from jaxlm.rendering.shading import basis_irradiance, luminance, rnm_lighting, shader_weights

    out = Optimized.load(outputs["optimized"])
    baked = Baked.load(baked_file)
    report = json.loads((outputs["optimized"] / "report.json").read_text())
    decoded = np.zeros_like(baked.texels)
    for t in ("hq_b0", "hq_b1", "hq_b2", "lq_b0", "lq_b1", "lq_b2"):
        decoded[:, texture_columns(t)] = decode_texture(out.textures[t])[out.remap_xy[:, 1], out.remap_xy[:, 0]]
    for config in ("hq", "lq"):
        lum = [luminance(rnm_lighting(np.maximum(basis_irradiance(x, config), 0), shader_weights(len(x))))
               .astype(np.float64) for x in (decoded, baked.texels)]
        floor = 1e-3 * lum[1].mean()
        expect = np.abs(np.log2(lum[0] + floor) - np.log2(lum[1] + floor)).mean()
        assert report["shaded_dlog2"][config] == pytest.approx(expect, rel=1e-4)
    assert report["shaded_dlog2"]["max"] == max(report["shaded_dlog2"]["hq"], report["shaded_dlog2"]["lq"])
