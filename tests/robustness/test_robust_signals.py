"""Stop signals at chosen moments of `jaxlm bake`, `merge` and `optimize` run as subprocesses:
SIGINT exits 130, SIGTERM 143, SIGHUP 129, with no traceback, no "Exception ignored", no
output and no temporary left, and every file that was there (an older output, the files a
user keeps in OUT or the EXR folder) unchanged byte for byte. A run the signal reaches only
after it ended exits 0 with its whole output. A SIGKILLed run's temporaries are removed by
the next run.

The quick part stops each command at 2-3 fixed moments; the sweep (slow) at seeded random
moments from 0.1 s to about the end of a run.
"""

from __future__ import annotations

import random
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from robustness_helpers import (BAKE_FAST, EXR_FILES, MARK, TEMP_RE, Result, Stopped, assert_intact, assert_no_crash,
                                error_lines, jaxlm_argv, run_and_signal, run_cli, signal_name, snapshot, temporaries,
                                write_user_files)

EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}
# about how long each run takes on 2 idle cores (start-up included): the sweep's range
RUN_S = {"bake": 4.0, "merge": 9.0, "optimize": 17.0}   # optimize: layout auto, 1.3x the single layout


def prepare(command: str, work: Path, cornell) -> list[str]:
    """Inputs and older outputs for `command` in work; returns its arguments."""
    if command == "bake":
        (work / "baked.npz").write_bytes(b"an older bake that must survive\n")
        cornell.copy_exr(work / "exr")
        write_user_files(work / "exr")
        return ["bake", "cornell", *BAKE_FAST, "-o", "baked.npz", "--exr", "exr"]
    cornell.copy_baked(work / "baked.npz")
    if command == "merge":
        (work / "merged.npz").write_bytes(b"an older merge that must survive\n")
        return ["merge", "baked.npz", "-o", "merged.npz"]
    cornell.copy_out(work / "out")
    write_user_files(work / "out")
    return ["optimize", "baked.npz", "-o", "out"]


def output_is_whole(command: str, work: Path, capsys) -> None:
    """After a run that finished: its output complete, the user's files still there."""
    if command == "bake":
        with np.load(work / "baked.npz") as f:
            assert f["texels"].shape[1] == 30
        assert {p.name for p in (work / "exr").iterdir()} >= {*EXR_FILES, MARK, "notes.txt", "sub"}
    elif command == "merge":
        with np.load(work / "merged.npz") as f:
            assert "group" in f.files
    else:
        res = run_cli(capsys, "verify", "baked.npz", "out")
        assert res.code == 0, res
        assert (work / "out" / "notes.txt").read_text().startswith("my own")
    assert temporaries(work) == []


def check_stop(stopped, command, sig, before, work, capsys) -> None:
    res = stopped.result
    where = f"{signal_name(sig)} at {stopped.after_s:.2f} s:\n{res}"
    assert_no_crash(res)
    if res.code == EXIT[sig] and "interrupted; after writing" in res.err:
        # The signal came after the output was renamed into place: the run says so, and what
        # it wrote is whole.
        assert stopped.signalled
        output_is_whole(command, work, capsys)
    elif res.code == EXIT[sig]:
        assert stopped.signalled
        assert "interrupted" in res.err and "no output written" in res.err, where
        assert error_lines(res.err)[-1].startswith(f"jaxlm {command}: interrupted"), where
        try:
            assert_intact(before, work)
        except AssertionError as e:
            raise AssertionError(f"{e}\n{where}") from None
    elif res.code == 0:
        output_is_whole(command, work, capsys)     # it had finished
    else:
        pytest.fail(f"expected exit {EXIT[sig]} (or 0 after a finished run): {where}")


def stop_at(command, sig, at_s, work, cornell, capsys, **kwargs):
    args = prepare(command, work, cornell)
    before = snapshot(work)
    stopped = run_and_signal(args, cwd=work, sig=sig, at_s=at_s, **kwargs)
    check_stop(stopped, command, sig, before, work, capsys)
    return stopped


def temp_appeared(work: Path):
    """True once a jaxlm temporary appears in work (the run is writing its output)."""
    return lambda: any(TEMP_RE.match(p.name) for p in work.iterdir())


# ----------------------------------------------------------------------------- quick
@pytest.mark.parametrize("at_s", [0.1, 1.0, 2.5])
@pytest.mark.parametrize("command", ["bake", "merge", "optimize"])
def test_sigint_leaves_nothing(capsys, work, cornell, command, at_s):
    stopped = stop_at(command, signal.SIGINT, at_s, work, cornell, capsys)   # a finished run: output whole
    if not stopped.signalled:   # on a quiet machine the small bake can end before 2.5 s
        pytest.skip(f"the run ended before {at_s} s; its output was checked whole")


@pytest.mark.parametrize("command, sig", [("bake", signal.SIGTERM), ("optimize", signal.SIGHUP)])
def test_sigterm_and_sighup_leave_nothing(capsys, work, cornell, command, sig):
    stop_at(command, sig, 1.5, work, cornell, capsys)


def test_sigint_while_the_bake_writes_its_output(capsys, work, cornell):
    """The signal lands as soon as the bake's temporary exists: in the commit itself."""
    args = prepare("bake", work, cornell)
    before = snapshot(work)
    stopped = run_and_signal(args, cwd=work, sig=signal.SIGINT, when=temp_appeared(work), poll_s=0.0005)
    check_stop(stopped, "bake", signal.SIGINT, before, work, capsys)


def test_two_quick_ctrl_c_are_one_clean_stop(capsys, work, cornell):
    args = prepare("bake", work, cornell)
    before = snapshot(work)
    proc = subprocess.Popen(jaxlm_argv(*args), cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    for _ in range(3):
        proc.send_signal(signal.SIGINT)
        time.sleep(0.03)
    out, err = proc.communicate(timeout=120)
    check_stop(Stopped(Result(proc.returncode, out, err), True, 2.0), "bake", signal.SIGINT, before, work, capsys)


def test_a_sigkilled_bake_leaves_only_temporaries_the_next_run_removes(capsys, work, cornell):
    args = prepare("bake", work, cornell)
    before = snapshot(work)
    stopped = run_and_signal(args, cwd=work, sig=signal.SIGKILL, when=temp_appeared(work), poll_s=0.0005)
    assert stopped.result.code in (-signal.SIGKILL, 0), stopped.result
    if stopped.result.code == 0:
        pytest.skip("the bake finished before the kill")
    assert_intact(before, work, temps_ok=True)       # killed: nothing lost, perhaps temporaries
    res = run_cli(capsys, *args, "--quiet")
    assert res.code == 0, res
    assert temporaries(work) == []
    assert (work / "exr" / "notes.txt").read_text().startswith("my own")


# ----------------------------------------------------------------------------- sweep (slow)
def _sweep():
    rng = random.Random(20261217)
    cases = []
    for command, run_s in RUN_S.items():
        for sig, count in ((signal.SIGINT, 6), (signal.SIGTERM, 2), (signal.SIGHUP, 2)):
            for _ in range(count):
                cases.append(pytest.param(command, sig, round(rng.uniform(0.1, run_s), 2),
                                          id=f"{command}-{signal_name(sig)}-{len(cases)}"))
    return cases


@pytest.mark.slow
@pytest.mark.parametrize("command, sig, at_s", _sweep())
def test_signal_sweep(capsys, work, cornell, command, sig, at_s):
    stop_at(command, sig, at_s, work, cornell, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["merge", "optimize"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_while_writing_the_output(capsys, work, cornell, command, sig):
    args = prepare(command, work, cornell)
    before = snapshot(work)
    stopped = run_and_signal(args, cwd=work, sig=sig, when=temp_appeared(work), poll_s=0.0005)
    check_stop(stopped, command, sig, before, work, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["merge", "optimize"])
def test_a_sigkilled_run_leaves_only_temporaries_the_next_run_removes(capsys, work, cornell, command):
    args = prepare(command, work, cornell)
    before = snapshot(work)
    stopped = run_and_signal(args, cwd=work, sig=signal.SIGKILL, when=temp_appeared(work), poll_s=0.0005)
    if stopped.result.code == 0:
        pytest.skip("the run finished before the kill")
    assert stopped.result.code == -signal.SIGKILL, stopped.result
    assert_intact(before, work, temps_ok=True)
    res = run_cli(capsys, *args, *(["-q"] if command == "optimize" else []))
    assert res.code == 0, res
    assert temporaries(work) == []
    output_is_whole(command, work, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("first, second", [(signal.SIGINT, signal.SIGTERM), (signal.SIGHUP, signal.SIGINT)])
def test_the_first_of_two_signals_sets_the_exit_code(capsys, work, cornell, first, second):
    args = prepare("optimize", work, cornell)
    before = snapshot(work)
    proc = subprocess.Popen(jaxlm_argv(*args), cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    proc.send_signal(first)
    time.sleep(0.02)
    if proc.poll() is None:
        proc.send_signal(second)
    out, err = proc.communicate(timeout=120)
    check_stop(Stopped(Result(proc.returncode, out, err), True, 3.0), "optimize", first, before, work, capsys)
