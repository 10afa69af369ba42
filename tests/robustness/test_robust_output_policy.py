"""The output policy, command by command: a destination where writing could lose a user's
files is refused before any work (exit 2, one line `jaxlm CMD: error: ...`) and every file
that was there stays byte for byte; allowed replacements keep the files jaxlm did not write.

Runs the CLI in-process (jaxlm.cli.main); each test works in its own working folder.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from robustness_helpers import (BAKE_FAST, EXR_FILES, MARK, assert_intact, assert_one_error,
                                assert_verify_reports, dead_pid, run_cli, snapshot, temporaries,
                                write_user_files)

LONG = "n" * 246 + ".npz"          # a 250-character file name
LONG_DIR = "d" * 250
DEEP = "/".join(["abcdefgh"] * 560) + "/x.npz"     # a 5000-character path of short names


def scene_with_mesh(folder: Path) -> Path:
    """s.json referencing box.obj (a cube) beside it, lit by a sun."""
    folder.mkdir(parents=True, exist_ok=True)
    verts = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    quads = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    lines = [f"v {x} {y} {z}" for x, y, z in verts]
    lines += [f"f {a} {b} {c}\nf {a} {c} {d}" for a, b, c, d in quads]
    (folder / "box.obj").write_text("\n".join(lines) + "\n")
    scene = {"meshes": [{"path": "box.obj"}],
             "lights": [{"type": "directional", "direction": [-0.3, -1, -0.2], "irradiance": [2, 2, 2]}],
             "bake": {"resolution": 32, "samples": 4, "bounces": 0}}
    (folder / "s.json").write_text(json.dumps(scene))
    return folder / "s.json"


def refused(capsys, root: Path, command: str, *args, needles=(), quiet_ok=False):
    """Run `jaxlm COMMAND ARGS`, expect a refusal before any work with root untouched."""
    before = snapshot(root)
    res = run_cli(capsys, command, *args)
    assert_one_error(res, command, *needles)
    if not quiet_ok:
        assert res.out == "", f"work was done before the refusal:\n{res}"
    assert_intact(before, root)
    return res


# ============================================================================ bake
def test_bake_output_inside_its_exr_folder_is_refused(capsys, work):
    old = work / "r" / "out"
    write_user_files(old, ("older.txt", "older.exr", "baked.npz"))
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "r/out/baked.npz", "--exr", "r/out")
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "r/out/baked.npz", "--exr", "r/out", "--force")
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "r/out/deeper/baked.npz", "--exr", "r/out",
            "--force")


def test_bake_output_inside_an_earlier_exr_output_is_refused(capsys, work, cornell):
    cornell.copy_exr(work / "exr")
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "exr/baked.npz", "--exr", "exr")


def test_bake_output_and_exr_folder_the_same_path_is_refused(capsys, work):
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "same", "--exr", "same")
    assert not (work / "same").exists()


def test_bake_scene_onto_itself_is_refused(capsys, work):
    scene = scene_with_mesh(work / "scene")
    refused(capsys, work, "bake", scene, "-o", scene, needles=("s.json",))
    refused(capsys, work, "bake", "scene/s.json", "-o", "./scene/../scene/s.json")


def test_bake_mesh_onto_itself_is_refused(capsys, work):
    scene_with_mesh(work / "scene")
    refused(capsys, work, "bake", "scene/box.obj", "-o", "scene/box.obj", needles=("box.obj",))


def test_bake_output_onto_the_mesh_its_scene_reads_is_refused(capsys, work):
    """s.json reads box.obj: writing baked.npz over box.obj would destroy an input."""
    scene_with_mesh(work / "scene")
    refused(capsys, work, "bake", "scene/s.json", "-o", "scene/box.obj", needles=("box.obj",))


def test_bake_output_an_existing_folder_is_refused(capsys, work):
    write_user_files(work / "results")
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "results")


@pytest.mark.parametrize("option", ["-o", "--exr"])
def test_bake_into_the_working_folder_is_refused(capsys, work, option):
    write_user_files(work)
    args = ["-o", "."] if option == "-o" else ["-o", "../elsewhere.npz", "--exr", ".", "--force"]
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, *args)
    assert not (work.parent / "elsewhere.npz").exists()


def test_bake_exr_a_folder_above_the_working_folder_is_refused(capsys, work, monkeypatch):
    (work / "deep").mkdir()
    monkeypatch.chdir(work / "deep")
    write_user_files(work)
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", str(work / "x.npz"), "--exr", str(work), "--force")


def test_bake_exr_into_a_user_folder_needs_force_and_keeps_its_files(capsys, work):
    docs = work / "docs"
    write_user_files(docs, ("notes.txt", "sub/keep.md", "picture.png"))
    before = snapshot(work)
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "docs", needles=("docs",))
    res = run_cli(capsys, "bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "docs", "--force", "--quiet")
    assert res.code == 0, res
    assert_intact(before, work, new_ok=["baked.npz", *(f"docs/{n}" for n in (*EXR_FILES, MARK))])
    for name in EXR_FILES:
        assert (docs / name).stat().st_size > 0
    # now an --exr output: replacing it needs no --force, and the user's files still stay
    before = snapshot(work)
    res = run_cli(capsys, "bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "docs", "--quiet")
    assert res.code == 0, res
    assert_intact(before, work, changed_ok=["baked.npz", *(f"docs/{n}" for n in (*EXR_FILES, MARK))])
    for name in ("notes.txt", "sub/keep.md", "picture.png"):
        assert (docs / name).read_text().startswith("my own")


def test_bake_exr_a_file_is_refused(capsys, work):
    (work / "maps").write_text("a file, not a folder\n")
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "maps", "--force")


def test_bake_exr_an_optimize_output_is_refused_without_force(capsys, work, cornell):
    cornell.copy_out(work / "out")
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "out")


def test_bake_exr_the_folder_holding_the_scene_is_refused(capsys, work):
    scene_with_mesh(work / "scene")
    refused(capsys, work, "bake", "scene/s.json", "-o", "baked.npz", "--exr", "scene")
    refused(capsys, work, "bake", "scene/s.json", "-o", "baked.npz", "--exr", "scene", "--force")


@pytest.mark.parametrize("which", ["-o", "--exr"])
def test_bake_a_250_character_name_is_one_error(capsys, work, which):
    args = ["-o", LONG] if which == "-o" else ["-o", "baked.npz", "--exr", LONG_DIR]
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, *args)


def test_bake_a_5000_character_path_is_one_error(capsys, work):
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", DEEP)
    assert not (work / "abcdefgh").exists()


def test_bake_below_a_file_is_refused_before_work(capsys, work):
    (work / "notes.txt").write_text("a file\n")
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "notes.txt/baked.npz")
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "notes.txt/maps")


@pytest.mark.parametrize("target", ["/proc/jaxlm-robustness.npz", "/proc/self/jaxlm-robustness.npz",
                                    "/sys/jaxlm-robustness.npz"])
def test_bake_into_an_unwritable_system_folder_is_refused_before_work(capsys, work, target):
    """Root may write nearly anywhere, but not into /proc or /sys: the policy must find that
    out before the bake, not after it."""
    refused(capsys, work, "bake", "cornell", *BAKE_FAST, "-o", target)
    assert not os.path.exists(target)


def test_bake_replaces_a_previous_output_file(capsys, work):
    (work / "baked.npz").write_bytes(b"an older bake")
    res = run_cli(capsys, "bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--quiet")
    assert res.code == 0, res
    assert (work / "baked.npz").read_bytes()[:2] == b"PK" and temporaries(work) == []


def test_bake_removes_temporaries_of_killed_runs(capsys, work, cornell):
    cornell.copy_exr(work / "exr")
    pid = dead_pid()
    stale = [work / f".baked.npz.jaxlm-{pid}-abc123.tmp", work / f".exr.jaxlm-{pid}-old.tmp"]
    stale[0].write_bytes(b"half a file")
    write_user_files(work / f".exr.jaxlm-{pid}-def456.tmp", ("hq_dir.exr",))
    stale.append(work / f".exr.jaxlm-{pid}-def456.tmp")
    (work / f".exr.jaxlm-{pid}-old.tmp").mkdir()
    live = work / f".baked.npz.jaxlm-{os.getpid()}-live99.tmp"     # a running process's: kept
    live.write_bytes(b"being written")
    res = run_cli(capsys, "bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "exr", "--quiet")
    assert res.code == 0, res
    left = [p.name for p in stale if p.exists()]
    assert left == [], f"stale temporaries left: {left}"
    assert live.read_bytes() == b"being written"


# ============================================================================ merge
def test_merge_onto_its_input_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    refused(capsys, work, "merge", "b.npz", "-o", "b.npz", needles=("b.npz",))
    refused(capsys, work, "merge", "b.npz", "-o", str(work / "." / "b.npz"))


def test_merge_onto_a_link_to_its_input_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    (work / "link.npz").symlink_to("b.npz")
    refused(capsys, work, "merge", "b.npz", "-o", "link.npz")
    refused(capsys, work, "merge", "link.npz", "-o", "b.npz")


def test_merge_output_an_existing_folder_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    write_user_files(work / "merged.npz")
    refused(capsys, work, "merge", "b.npz", "-o", "merged.npz")


def test_merge_into_the_working_folder_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    refused(capsys, work, "merge", "b.npz", "-o", ".")


def test_merge_a_250_character_name_is_one_error(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    refused(capsys, work, "merge", "b.npz", "-o", LONG)


def test_merge_below_a_file_or_in_proc_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    refused(capsys, work, "merge", "b.npz", "-o", "b.npz/merged.npz")
    refused(capsys, work, "merge", "b.npz", "-o", "/proc/jaxlm-robustness-merged.npz")


def test_merge_onto_its_input_by_another_spelling_is_refused(capsys, work, cornell):
    """The output equals the input by another spelling (a relative path through ..)."""
    cornell.copy_baked(work / "a" / "b.npz")
    refused(capsys, work, "merge", "a/b.npz", "-o", "a/../a/b.npz")


# ============================================================================ optimize
def test_optimize_into_a_user_folder_needs_force_and_keeps_its_files(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    docs = work / "r" / "docs"
    write_user_files(docs, ("notes.txt", "sub/keep.md", "report.json.bak"))
    before = snapshot(work)
    refused(capsys, work, "optimize", "baked.npz", "-o", "r/docs", "-q", needles=("r/docs",))
    res = run_cli(capsys, "optimize", "baked.npz", "-o", "r/docs", "-q", "--force")
    assert res.code == 0, res
    assert_intact(before, work, new_ok=[f"r/docs/{n}" for n in (*cornell.out_files, MARK)])
    assert json.loads((docs / MARK).read_text())["kind"] == "optimize"
    res = run_cli(capsys, "verify", "baked.npz", "r/docs")
    assert res.code == 0, res
    # OUT is now an optimize output: replacing it needs no --force and keeps the user's files
    before = snapshot(work)
    res = run_cli(capsys, "optimize", "baked.npz", "-o", "r/docs", "-q", "--seed", "1")
    assert res.code == 0, res
    assert_intact(before, work, changed_ok=[f"r/docs/{n}" for n in (*cornell.out_files, MARK)])


def test_optimize_onto_a_user_file_is_refused_even_with_force(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    (work / "notes.txt").write_text("my notes\n")
    refused(capsys, work, "optimize", "baked.npz", "-o", "notes.txt", "-q", needles=("notes.txt",))
    refused(capsys, work, "optimize", "baked.npz", "-o", "notes.txt", "-q", "--force")


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_optimize_into_the_working_folder_is_refused(capsys, work, cornell, force):
    cornell.copy_baked(work / "sub" / "baked.npz")
    write_user_files(work)
    refused(capsys, work, "optimize", "sub/baked.npz", "-o", ".", "-q", *force)
    refused(capsys, work, "optimize", "sub/baked.npz", "-o", "./", "-q", *force)


def test_optimize_onto_its_input_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    refused(capsys, work, "optimize", "baked.npz", "-o", "baked.npz", "-q", "--force")


def test_optimize_into_the_folder_holding_its_input_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "data" / "baked.npz")
    refused(capsys, work, "optimize", "data/baked.npz", "-o", "data", "-q", "--force")


def test_optimize_of_an_input_inside_an_earlier_out_into_that_out_is_refused(capsys, work, cornell):
    cornell.copy_out(work / "out")
    cornell.copy_baked(work / "out" / "baked.npz")
    refused(capsys, work, "optimize", "out/baked.npz", "-o", "out", "-q")


def test_optimize_into_an_exr_output_is_refused_without_force(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    cornell.copy_exr(work / "exr")
    refused(capsys, work, "optimize", "baked.npz", "-o", "exr", "-q")


def test_optimize_into_a_folder_with_a_garbage_mark_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    write_user_files(work / "out")
    (work / "out" / MARK).write_text("{not json")
    refused(capsys, work, "optimize", "baked.npz", "-o", "out", "-q")
    (work / "out" / MARK).write_text(json.dumps({"kind": ["optimize"], "files": "notes.txt"}))
    refused(capsys, work, "optimize", "baked.npz", "-o", "out", "-q")


def test_optimize_through_a_link_to_a_user_folder_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    write_user_files(work / "docs")
    (work / "link").symlink_to("docs")
    refused(capsys, work, "optimize", "baked.npz", "-o", "link", "-q")


def test_optimize_a_250_character_name_is_one_error(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    refused(capsys, work, "optimize", "baked.npz", "-o", LONG_DIR, "-q")


def test_optimize_below_a_file_or_in_proc_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    refused(capsys, work, "optimize", "baked.npz", "-o", "baked.npz/out", "-q")
    refused(capsys, work, "optimize", "baked.npz", "-o", "/proc/jaxlm-robustness-out", "-q", "--force")


def test_optimize_into_an_empty_folder_is_allowed(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    (work / "empty").mkdir()
    res = run_cli(capsys, "optimize", "baked.npz", "-o", "empty", "-q")
    assert res.code == 0, res
    assert sorted(p.name for p in (work / "empty").iterdir()) == sorted([*cornell.out_files, MARK])
    assert temporaries(work) == []


def quick_start_files_survive(capsys, work, cornell, with_report: bool) -> None:
    cornell.copy_baked(work / "baked.npz")
    cornell.copy_out(work / "out")
    res = run_cli(capsys, "render", "baked.npz", "--optimized", "out", "-o", "out/view.png", "--size", "24x24")
    assert res.code == 0, res
    if with_report:
        res = run_cli(capsys, "report", "out", "--baked", "baked.npz", "-o", "out/report.html", "--size", "16x16")
        assert res.code == 0, res
    else:
        (work / "out" / "report.html").write_text("<html>a page the user saved here</html>\n")
    assert run_cli(capsys, "verify", "baked.npz", "out").code == 0
    kept = {n: (work / "out" / n).read_bytes() for n in ("view.png", "report.html")}
    res = run_cli(capsys, "optimize", "baked.npz", "-o", "out", "-q", "--seed", "2")
    assert res.code == 0, res
    assert {n: (work / "out" / n).read_bytes() for n in kept} == kept
    assert run_cli(capsys, "verify", "baked.npz", "out").code == 0
    assert temporaries(work) == []


def test_quick_start_files_in_out_survive_a_new_optimize(capsys, work, cornell):
    """README's quick start puts view.png and report.html into OUT; optimizing again into
    OUT keeps them (jaxlm wrote them, but not as that optimize output)."""
    quick_start_files_survive(capsys, work, cornell, with_report=False)


@pytest.mark.slow
def test_quick_start_with_a_real_report_survives_a_new_optimize(capsys, work, cornell):
    quick_start_files_survive(capsys, work, cornell, with_report=True)


def test_optimize_removes_temporaries_of_killed_runs(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    cornell.copy_out(work / "out")
    pid = dead_pid()
    for name in (f".out.jaxlm-{pid}-x1y2z3.tmp", f".out.jaxlm-{pid}-old.tmp"):
        cornell.copy_out(work / name)
    res = run_cli(capsys, "optimize", "baked.npz", "-o", "out", "-q")
    assert res.code == 0, res
    assert temporaries(work) == []


# ============================================================================ render
def test_render_onto_its_input_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    refused(capsys, work, "render", "b.npz", "-o", "b.npz", "--size", "16x16", needles=("b.npz",))


@pytest.mark.parametrize("name", ["optimized.npz", "hq_b0.dds", "report.json", MARK])
def test_render_onto_a_file_of_its_optimized_input_is_refused(capsys, work, cornell, name):
    cornell.copy_baked(work / "b.npz")
    cornell.copy_out(work / "out")
    refused(capsys, work, "render", "b.npz", "--optimized", "out", "-o", f"out/{name}", "--size", "16x16")


def test_render_output_a_folder_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    cornell.copy_out(work / "out")
    refused(capsys, work, "render", "b.npz", "--optimized", "out", "-o", "out", "--size", "16x16")
    write_user_files(work / "pics")
    refused(capsys, work, "render", "b.npz", "-o", "pics", "--size", "16x16")
    refused(capsys, work, "render", "b.npz", "-o", ".", "--size", "16x16")


def test_render_bad_output_paths_are_one_error(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    for target in (LONG[:-4] + ".png", "b.npz/view.png", "/proc/jaxlm-robustness.png", DEEP[:-4] + ".png"):
        refused(capsys, work, "render", "b.npz", "-o", target, "--size", "16x16")


# ============================================================================ report
@pytest.mark.parametrize("name", ["report.json", "optimized.npz", "lq_dom.dds", MARK])
def test_report_onto_a_file_of_its_input_is_refused(capsys, work, cornell, name):
    cornell.copy_out(work / "out")
    refused(capsys, work, "report", "out", "-o", f"out/{name}", "--size", "16x16")


def test_report_onto_its_baked_input_or_a_folder_is_refused(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    cornell.copy_out(work / "out")
    refused(capsys, work, "report", "out", "--baked", "b.npz", "-o", "b.npz", "--size", "16x16")
    refused(capsys, work, "report", "out", "-o", "out", "--size", "16x16")
    refused(capsys, work, "report", "out", "-o", ".", "--size", "16x16")
    for target in (LONG[:-4] + ".html", "b.npz/r.html", "/proc/jaxlm-robustness.html"):
        refused(capsys, work, "report", "out", "-o", target, "--size", "16x16")


# ============================================================================ verify
def test_verify_writes_nothing(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    cornell.copy_out(work / "out")
    before = snapshot(work)
    res = run_cli(capsys, "verify", "b.npz", "out")
    assert res.code == 0 and "valid" in res.out, res
    assert_intact(before, work)


def test_verify_of_a_missing_or_file_out_reports_it(capsys, work, cornell):
    cornell.copy_baked(work / "b.npz")
    (work / "file").write_text("x")
    before = snapshot(work)
    for out in ("missing", "file"):
        assert_verify_reports(run_cli(capsys, "verify", "b.npz", out))
    assert_intact(before, work)
