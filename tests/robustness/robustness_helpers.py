"""Helpers of the fault-injection suite ("Nothing lost, ever"): run the CLI in-process or as
a subprocess, hash a folder tree before and after, find jaxlm's temporaries, interrupt a
run at a chosen moment.

Only `jaxlm.cli.main` is imported from the product (and that lazily), so the suite reads
the product the way a user does: through the command line.
"""

from __future__ import annotations

import hashlib
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

# .NAME.jaxlm-PID-XXXX.tmp (atomic_path / atomic_dir) and .NAME.jaxlm-PID-old.tmp (the
# fallback swap), at any depth.
TEMP_RE = re.compile(r"^\..+\.jaxlm-\d+-.*\.tmp$")
MARK = ".jaxlm-output"
TEXTURES = tuple(f"{c}_{m}" for c in ("hq", "lq") for m in ("dir", "dom", "b0", "b1", "b2"))
OUT_FILES = tuple(f"{t}.dds" for t in TEXTURES) + ("optimized.npz", "report.json")
EXR_FILES = tuple(f"{t}.exr" for t in TEXTURES)
BAKE_FAST = ("--resolution", "32", "--samples", "4")
CRASH_MARKERS = ("Traceback", "Exception ignored", "Fatal Python error", "Segmentation fault",
                 "core dumped")


# ----------------------------------------------------------------------------- trees
def snapshot(root: Path) -> dict[str, str]:
    """relative path -> sha256 of every file ('<dir>' for folders, '-> target' for links)."""
    root = Path(root)
    found: dict[str, str] = {}
    if not root.exists():
        return found
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            rel = str(path.relative_to(root))
            if path.is_symlink():
                found[rel] = "-> " + os.readlink(path)
            elif path.is_dir():
                found[rel] = "<dir>"
            else:
                found[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return found


def temporaries(root: Path) -> list[str]:
    """jaxlm temporaries anywhere under root."""
    return sorted(rel for rel in snapshot(root) if TEMP_RE.match(Path(rel).name))


def assert_intact(before: dict[str, str], root: Path, new_ok=(), changed_ok=(),
                  temps_ok: bool = False) -> dict[str, str]:
    """Every file of `before` still under root byte for byte (except `changed_ok` paths),
    nothing new except paths in or under `new_ok`, and no jaxlm temporary anywhere (unless
    temps_ok: a SIGKILLed run's may be left)."""
    after = snapshot(root)
    if temps_ok:
        new_ok = [*new_ok, *temporaries(root)]

    def allowed(rel: str, prefixes) -> bool:
        return any(rel == p or rel.startswith(p.rstrip("/") + "/") for p in prefixes)

    lost = sorted(k for k in before if k not in after and not allowed(k, changed_ok))
    changed = sorted(k for k in before if k in after and after[k] != before[k] and not allowed(k, changed_ok))
    new = sorted(k for k in after if k not in before and not allowed(k, new_ok))
    temps = [] if temps_ok else temporaries(root)
    assert not (lost or changed or new or temps), \
        f"lost {lost}; changed {changed}; unexpected new {new}; temporaries {temps}"
    return after


def write_user_files(folder: Path, names=("notes.txt", "sub/keep.md")) -> None:
    """Files a user put there (jaxlm never wrote them)."""
    for name in names:
        path = Path(folder) / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"my own {name}: do not lose me\n")


# ----------------------------------------------------------------------------- running
@dataclass
class Result:
    code: int | None
    out: str
    err: str

    def __str__(self) -> str:
        return f"exit {self.code}\n--- stdout\n{self.out[-3000:]}\n--- stderr\n{self.err[-3000:]}"


def run_cli(capsys, *args) -> Result:
    """`jaxlm ARGS` in this process (jaxlm.cli.main), its exit code and output."""
    from jaxlm.cli import main

    capsys.readouterr()
    try:
        code = main([str(a) for a in args])
    except SystemExit as e:        # argparse
        code = e.code
    out, err = capsys.readouterr()
    return Result(code, out, err)


def jaxlm_argv(*args) -> list[str]:
    return [sys.executable, "-m", "jaxlm", *(str(a) for a in args)]


def run_jaxlm(*args, cwd, timeout: float = 300, **popen) -> Result:
    """`python -m jaxlm ARGS` as a subprocess."""
    proc = subprocess.run(jaxlm_argv(*args), cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, **popen)
    return Result(proc.returncode, proc.stdout, proc.stderr)


def error_lines(err: str) -> list[str]:
    """The non-empty lines of stderr (progress-bar carriage returns split too)."""
    return [line.strip() for line in re.split(r"[\r\n]", err) if line.strip()]


def assert_no_crash(res: Result) -> None:
    for marker in CRASH_MARKERS:
        assert marker not in res.err, f"{marker!r} on stderr:\n{res}"
    assert res.code is None or res.code >= 0, f"killed by signal {-res.code}:\n{res}"


def assert_one_error(res: Result, command: str, *needles: str) -> None:
    """Exit 2, exactly one stderr line `jaxlm COMMAND: error: ...` (holding each needle),
    no traceback."""
    assert_no_crash(res)
    lines = error_lines(res.err)
    assert res.code == 2 and len(lines) == 1 and lines[0].startswith(f"jaxlm {command}: error:"), \
        f"expected one error line and exit 2:\n{res}"
    for needle in needles:
        assert needle in lines[0], f"the error does not name {needle!r}:\n{res}"


def assert_ok_or_one_error(res: Result, command: str) -> None:
    """Either a clean success or one error line with exit 2; never a crash."""
    assert_no_crash(res)
    if res.code != 0:
        assert_one_error(res, command)


def assert_verify_reports(res: Result) -> None:
    """`jaxlm verify` on a damaged OUT: exit 1 with every line `jaxlm verify: ...` (or one
    error line, exit 2); never a crash, never 'valid'."""
    assert_no_crash(res)
    lines = error_lines(res.err)
    if res.code == 2:
        assert_one_error(res, "verify")
        return
    assert res.code == 1, f"verify did not report the damage:\n{res}"
    assert lines and all(line.startswith("jaxlm verify:") for line in lines), f"stray stderr lines:\n{res}"
    assert "problem" in lines[-1], res


# ----------------------------------------------------------------------------- signals
@dataclass
class Stopped:
    result: Result
    signalled: bool        # the signal was sent while the process still ran
    after_s: float         # when it was sent


def handlers_installed(pid: int) -> bool:
    """Whether process `pid` catches SIGTERM and SIGHUP (Python alone catches only SIGINT):
    jaxlm.cli.stops has installed its handlers, the earliest a run can honour the promise."""
    try:
        with open(f"/proc/{pid}/status") as f:
            caught = next(int(line.split()[1], 16) for line in f if line.startswith("SigCgt:"))
    except (OSError, StopIteration):
        return False
    return all(caught >> (s - 1) & 1 for s in (signal.SIGTERM, signal.SIGHUP))


def run_and_signal(args, *, cwd, sig: int, at_s: float | None = None, when=None,
                   poll_s: float = 0.002, timeout: float = 300, preexec_fn=None) -> Stopped:
    """Start `jaxlm ARGS`; send `sig` `at_s` seconds after the start (but not before jaxlm's
    handlers are installed: before that the interpreter itself is still starting, which on
    a loaded machine can take longer than 0.1 s), or as soon as `when()` is true (polled
    every poll_s); wait for the end."""
    start = time.monotonic()
    proc = subprocess.Popen(jaxlm_argv(*args), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=preexec_fn)
    try:
        signalled = False
        sent_at = -1.0
        while proc.poll() is None and not handlers_installed(proc.pid) and time.monotonic() - start < 60:
            time.sleep(0.001)
        if when is None:
            time.sleep(max(0.0, at_s - (time.monotonic() - start)))
        else:
            while proc.poll() is None and not when() and time.monotonic() - start < timeout:
                time.sleep(poll_s)
        if proc.poll() is None:
            proc.send_signal(sig)
            signalled, sent_at = True, time.monotonic() - start
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return Stopped(Result(proc.returncode, out, err), signalled, sent_at)


def dead_pid() -> int:
    """The pid of a process that has ended (for fake temporaries of a killed run)."""
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def signal_name(sig: int) -> str:
    return signal.Signals(sig).name


if __name__ == "__main__":          # `python robustness_helpers.py snapshot DIR` (inside a namespace)
    import json

    print(json.dumps(snapshot(Path(sys.argv[2]))))
