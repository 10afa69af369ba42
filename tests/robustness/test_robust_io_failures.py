"""The world failing around a run: two writers of one OUT at once, a full destination (a
file-size limit, a tiny tmpfs), a read-only destination (a read-only bind mount), a reader
that goes away (`| head -1`, a closed stdout, /dev/full). Each ends in a whole output or in
one error line and exit 2 with nothing left behind; no traceback either way.

Mounts are made inside a private mount namespace (`unshare -m`), so nothing outside the
test sees them; where that is not allowed those tests skip, saying so. (The tests run as
root, for whom chmod makes nothing read-only: hence the mounts.)
"""

from __future__ import annotations

import json
import os
import resource
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robustness_helpers import (BAKE_FAST, MARK, Result, assert_intact, assert_no_crash, assert_ok_or_one_error,
                                assert_one_error, error_lines, jaxlm_argv, run_cli, run_jaxlm, snapshot,
                                temporaries, write_user_files)


# ----------------------------------------------------------------------------- two writers
def start(args, cwd) -> subprocess.Popen:
    return subprocess.Popen(jaxlm_argv(*args), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, timeout=600) -> Result:
    out, err = proc.communicate(timeout=timeout)
    return Result(proc.returncode, out, err)


def check_writers(results, command: str) -> None:
    """Each writer succeeded or refused cleanly in one line; at least one succeeded."""
    for res in results:
        assert_no_crash(res)
        if res.code != 0:
            assert_one_error(res, command)
    assert any(res.code == 0 for res in results), "\n\n".join(map(str, results))


@pytest.mark.slow     # two optimize subprocesses: ~25 s of both cores
def test_two_optimize_runs_into_one_out(capsys, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    cornell.copy_out(work / "out")
    write_user_files(work / "out")
    procs = [start(["optimize", "baked.npz", "-o", "out", "-q", "--layout", "blocks", "--seed", str(seed)], work)
             for seed in (0, 1)]   # one layout: the race, not the choice, is tested
    results = [finish(p) for p in procs]
    check_writers(results, "optimize")
    res = run_cli(capsys, "verify", "baked.npz", "out")
    assert res.code == 0, f"{res}\n\nthe writers:\n" + "\n\n".join(map(str, results))
    assert json.loads((work / "out" / MARK).read_text())["kind"] == "optimize"
    assert (work / "out" / "notes.txt").read_text().startswith("my own")
    assert temporaries(work) == []


@pytest.mark.slow
def test_three_optimize_runs_into_a_new_out(capsys, work, cornell):
    """No OUT yet: the writers race to create it (rename onto a folder another just made)."""
    cornell.copy_baked(work / "baked.npz")
    procs = [start(["optimize", "baked.npz", "-o", "new/out", "-q", "--layout", "blocks", "--seed", str(seed)], work)
             for seed in (0, 1, 2)]
    results = [finish(p) for p in procs]
    check_writers(results, "optimize")
    res = run_cli(capsys, "verify", "baked.npz", "new/out")
    assert res.code == 0, f"{res}\n\nthe writers:\n" + "\n\n".join(map(str, results))
    assert temporaries(work) == []


@pytest.mark.slow
def test_two_bakes_into_one_output_and_exr_folder(work):
    write_user_files(work / "exr")
    (work / "exr" / MARK).write_text(json.dumps({"kind": "exr", "files": []}))
    args = ["bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "exr", "--quiet", "--force"]
    results = [finish(p) for p in [start(args, work), start([*args, "--seed", "5"], work)]]
    check_writers(results, "bake")
    with np.load(work / "baked.npz") as f:
        assert f["texels"].shape[1] == 30
    assert (work / "exr" / "notes.txt").read_text().startswith("my own")
    assert temporaries(work) == []


# ----------------------------------------------------------------------------- a full destination
def file_size_limit(limit: int):
    def preexec():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return preexec


def test_bake_past_a_file_size_limit_is_one_error(work):
    """RLIMIT_FSIZE makes the write of baked.npz (about 120 kB) fail with EFBIG."""
    (work / "baked.npz").write_bytes(b"an older bake\n")
    write_user_files(work)
    before = snapshot(work)
    res = run_jaxlm("bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--quiet", cwd=work,
                    preexec_fn=file_size_limit(16 * 1024))
    assert_one_error(res, "bake")
    assert_intact(before, work)


def test_bake_exr_maps_past_a_file_size_limit_are_one_error(work, cornell):
    """The limit stops the first EXR map (written by the OpenEXR library)."""
    cornell.copy_exr(work / "exr")
    write_user_files(work / "exr")
    before = snapshot(work)
    res = run_jaxlm("bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "exr", "--quiet", cwd=work,
                    preexec_fn=file_size_limit(512))
    assert_one_error(res, "bake")
    assert_intact(before, work)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["merge", "optimize", "render", "report"])
def test_other_commands_past_a_file_size_limit_are_one_error(work, cornell, command):
    cornell.copy_baked(work / "baked.npz")
    cornell.copy_out(work / "out")
    write_user_files(work / "out")
    args = {"merge": ["merge", "baked.npz", "-o", "merged.npz"],
            "optimize": ["optimize", "baked.npz", "-o", "out", "-q"],
            "render": ["render", "baked.npz", "-o", "view.png", "--size", "256x256"],
            "report": ["report", "out", "--baked", "baked.npz", "-o", "page.html", "--size", "64x64"]}[command]
    before = snapshot(work)
    res = run_jaxlm(*args, cwd=work, preexec_fn=file_size_limit(4 * 1024))
    assert_one_error(res, command)
    assert_intact(before, work)


# ----------------------------------------------------------------------------- mounts
@pytest.fixture(scope="session")
def private_mounts(tmp_path_factory) -> None:
    """Skip unless this process may mount a tmpfs in a private mount namespace."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1): cannot make a private mount namespace")
    probe = tmp_path_factory.mktemp("mount-probe")
    proc = subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {probe} && "
                           f"mount --bind {probe} {probe} && mount -o remount,bind,ro {probe}"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount in a private namespace (needs CAP_SYS_ADMIN): {proc.stderr.strip()}")


def in_namespace(work: Path, mount: str, setup: str, args: list[str], timeout=300) -> tuple[Result, dict]:
    """Run `jaxlm ARGS` in a private mount namespace where `mount` (shell commands) has
    mounted something on work/mnt after `setup` filled it; returns the result and the
    snapshot of work/mnt seen from inside, just before and after the run."""
    mnt = work / "mnt"
    mnt.mkdir(exist_ok=True)
    helpers = Path(__file__).with_name("robustness_helpers.py")
    snap = shlex.join([sys.executable, str(helpers), "snapshot", str(mnt)])
    script = "\n".join([
        "set -e",
        mount.format(mnt=shlex.quote(str(mnt))),
        setup.format(mnt=shlex.quote(str(mnt))),
        f"{snap} > {work}/before.json",
        "set +e",
        f"{shlex.join(jaxlm_argv(*args))} > {work}/stdout 2> {work}/stderr; echo $? > {work}/rc",
        f"{snap} > {work}/after.json",
    ])
    proc = subprocess.run(["unshare", "-m", "sh", "-c", script], cwd=work, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    res = Result(int((work / "rc").read_text()), (work / "stdout").read_text(), (work / "stderr").read_text())
    before, after = (json.loads((work / n).read_text()) for n in ("before.json", "after.json"))
    return res, {"before": before, "after": after}


def assert_inside_intact(states: dict) -> None:
    lost_or_changed = sorted(k for k, v in states["before"].items() if states["after"].get(k) != v)
    new = sorted(set(states["after"]) - set(states["before"]))
    assert not lost_or_changed and not new, f"lost or changed {lost_or_changed}; new {new}"


TMPFS = "mount -t tmpfs -o size={size} tmpfs {{mnt}}"
READ_ONLY = "mount -t tmpfs -o size=1m tmpfs {mnt} && mount --bind {mnt} {mnt} && mount -o remount,bind,ro {mnt}"
OLD_FILES = "printf 'an older bake' > {mnt}/baked.npz && printf 'my notes' > {mnt}/notes.txt"


@pytest.mark.slow
def test_bake_onto_a_full_tmpfs_is_one_error(private_mounts, work):
    res, states = in_namespace(work, TMPFS.format(size="64k"), OLD_FILES,
                               ["bake", "cornell", *BAKE_FAST, "-o", str(work / "mnt" / "baked.npz"), "--quiet"])
    assert_one_error(res, "bake")
    assert "No space left" in res.err, res
    assert_inside_intact(states)


@pytest.mark.slow
def test_optimize_onto_a_full_tmpfs_is_one_error(private_mounts, work, cornell):
    cornell.copy_baked(work / "baked.npz")
    setup = f"cp -r {shlex.quote(str(cornell.out))} {{mnt}}/out && printf 'my notes' > {{mnt}}/out/notes.txt"
    size = sum(p.stat().st_size for p in cornell.out.iterdir()) + 24 * 1024   # the old OUT and a little
    res, states = in_namespace(work, TMPFS.format(size=size), setup,
                               ["optimize", str(work / "baked.npz"), "-o", str(work / "mnt" / "out"), "-q"])
    assert_one_error(res, "optimize")
    assert_inside_intact(states)


def test_bake_into_a_read_only_folder_is_refused_before_work(private_mounts, work):
    res, states = in_namespace(work, READ_ONLY, "true",
                               ["bake", "cornell", *BAKE_FAST, "-o", str(work / "mnt" / "baked.npz")])
    assert_one_error(res, "bake")
    assert res.out == "", f"the bake ran before the refusal:\n{res}"
    assert_inside_intact(states)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["merge", "optimize", "render", "report", "bake-exr"])
def test_other_commands_into_a_read_only_folder_are_refused(private_mounts, work, cornell, command):
    cornell.copy_baked(work / "baked.npz")
    cornell.copy_out(work / "out")
    ro = str(work / "mnt")
    args = {"merge": ["merge", "baked.npz", "-o", f"{ro}/merged.npz"],
            "optimize": ["optimize", "baked.npz", "-o", f"{ro}/out", "-q"],
            "render": ["render", "baked.npz", "-o", f"{ro}/view.png", "--size", "16x16"],
            "report": ["report", "out", "--baked", "baked.npz", "-o", f"{ro}/page.html", "--size", "16x16"],
            "bake-exr": ["bake", "cornell", *BAKE_FAST, "-o", "b.npz", "--exr", f"{ro}/exr"]}[command]
    res, states = in_namespace(work, READ_ONLY, "true", args)
    assert_one_error(res, command.split("-")[0])
    assert_inside_intact(states)
    assert not (work / "b.npz").exists()


# ----------------------------------------------------------------------------- readers that go away
def bake_is_whole(work: Path) -> None:
    with np.load(work / "baked.npz") as f:
        assert f["texels"].shape == (555, 30)
    assert temporaries(work) == []


def test_bake_piped_into_head_still_writes_its_output(work):
    cmd = f"{shlex.join(jaxlm_argv('bake', 'cornell', *BAKE_FAST, '-o', 'baked.npz'))} | head -1; " \
          "exit ${PIPESTATUS[0]}"
    proc = subprocess.run(["bash", "-c", cmd], cwd=work, capture_output=True, text=True, timeout=300)
    res = Result(proc.returncode, proc.stdout, proc.stderr)
    assert_no_crash(res)
    assert res.code == 0 and len(res.out.splitlines()) == 1, res
    bake_is_whole(work)


@pytest.mark.slow
def test_bake_into_a_pipe_whose_reader_is_gone_still_writes_its_output(work):
    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run(jaxlm_argv("bake", "cornell", *BAKE_FAST, "-o", "baked.npz"), cwd=work, stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=300)
    finally:
        os.close(w)
    res = Result(proc.returncode, "", proc.stderr)
    assert_no_crash(res)
    assert res.code == 0 and error_lines(res.err) == [], res
    bake_is_whole(work)


@pytest.mark.slow
def test_bake_with_stdout_closed_still_writes_its_output(work):
    cmd = f"exec 1>&-; exec {shlex.join(jaxlm_argv('bake', 'cornell', *BAKE_FAST, '-o', 'baked.npz'))}"
    proc = subprocess.run(["bash", "-c", cmd], cwd=work, capture_output=True, text=True, timeout=300)
    res = Result(proc.returncode, proc.stdout, proc.stderr)
    assert_no_crash(res)
    assert res.code == 0, res
    bake_is_whole(work)


@pytest.mark.slow
def test_bake_with_stdout_on_a_full_device_ends_whole_or_in_one_line(work):
    """/dev/full: every write to stdout fails with ENOSPC. Either the bake ignores its
    progress lines and writes baked.npz, or it stops with one line and writes nothing."""
    with open("/dev/full", "w") as full:
        proc = subprocess.run(jaxlm_argv("bake", "cornell", *BAKE_FAST, "-o", "baked.npz"), cwd=work,
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=300)
    res = Result(proc.returncode, "", proc.stderr)
    assert_ok_or_one_error(res, "bake")
    if res.code == 0:
        bake_is_whole(work)
    else:
        assert list(work.iterdir()) == [], f"{res}\nleft: {list(work.iterdir())}"


@pytest.mark.slow
@pytest.mark.parametrize("command", ["merge", "optimize", "verify", "render"])
def test_other_commands_piped_into_head(work, cornell, command):
    cornell.copy_baked(work / "baked.npz")
    cornell.copy_out(work / "out")
    args = {"merge": ["merge", "baked.npz", "-o", "merged.npz"],
            "optimize": ["optimize", "baked.npz", "-o", "new"],
            "verify": ["verify", "baked.npz", "out"],
            "render": ["render", "baked.npz", "-o", "view.png", "--size", "16x16"]}[command]
    cmd = f"{shlex.join(jaxlm_argv(*args))} | head -c 1; exit ${{PIPESTATUS[0]}}"
    proc = subprocess.run(["bash", "-c", cmd], cwd=work, capture_output=True, text=True, timeout=300)
    res = Result(proc.returncode, proc.stdout, proc.stderr)
    assert_no_crash(res)
    assert res.code == 0, res
    assert temporaries(work) == []
    if command == "merge":
        with np.load(work / "merged.npz") as f:
            assert "group" in f.files
    if command == "optimize":
        assert run_jaxlm("verify", "baked.npz", "new", cwd=work).code == 0
    if command == "render":
        assert (work / "view.png").read_bytes()[:4] == b"\x89PNG"
