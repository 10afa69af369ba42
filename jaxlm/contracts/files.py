"""The output policy (nothing lost, ever), atomic writes and validated npz reads.

Every output goes to a temporary file or folder beside its target and is renamed into place
only when complete, so an interrupted run never leaves a half-written file. `check_output`
refuses, before any work, a destination where writing could lose a user's files.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import glob
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator, Mapping

import numpy as np

from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.interrupts import commit, held

_UMASK = os.umask(0)
os.umask(_UMASK)
OUTPUT_MARK = ".jaxlm-output"   # a folder jaxlm wrote holds this file: {"kind": ...}
_NAME_MAX = 255 - 40            # room for the temporary name's prefix and suffix
_RENAME_EXCHANGE = 2


def _temp_name(path: Path) -> str:
    """Prefix of this process's temporary names beside `path`: .NAME.jaxlm-PID-"""
    return f".{path.name}.jaxlm-{os.getpid()}-"


def _is_temporary(folder: Path) -> bool:
    """Whether `folder` is (inside) a jaxlm temporary: files written there are not outputs yet."""
    return any(".jaxlm-" in part and part.endswith(".tmp") for part in folder.parts)


def _stale_temps(path: Path) -> list[Path]:
    """Temporaries beside `path` left by jaxlm processes that no longer run."""
    stale = []
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.jaxlm-*.tmp"):
        pid = tmp.name[len(path.name) + 8:].split("-")[0]
        if pid.isdigit() and not _alive(int(pid)):
            stale.append(tmp)
    return stale


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(path: Path) -> None:
    """Remove a file or folder tree (that jaxlm wrote) if it is there."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _manifest(folder: Path) -> dict:
    """A folder's OUTPUT_MARK ({"kind": str, "files": [names]}), {} if it has none."""
    try:
        mark = json.loads((folder / OUTPUT_MARK).read_text())
    except (OSError, ValueError):
        return {}
    return mark if isinstance(mark, dict) else {}


def output_kind(folder: str | os.PathLike) -> str | None:
    """The kind of jaxlm output a folder holds (its OUTPUT_MARK), None if it is not one."""
    kind = _manifest(Path(folder)).get("kind")
    return kind if isinstance(kind, str) else None


def _keep_foreign(old: Path, new: Path) -> None:
    """Carry into `new` every entry of `old` that jaxlm did not write there (not in its
    manifest) and `new` does not replace: hard links (copies where links fail), so an
    interrupt before the swap loses nothing."""
    ours = set(_manifest(old).get("files", [])) | {OUTPUT_MARK}
    for entry in old.iterdir():
        if entry.name in ours or (new / entry.name).exists():
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.copytree(entry, new / entry.name, symlinks=True)
        else:
            try:
                os.link(entry, new / entry.name, follow_symlinks=False)
            except OSError:
                shutil.copy2(entry, new / entry.name, follow_symlinks=False)


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def check_output(path: str | os.PathLike, *, inputs=(), kind: str | None = None, force: bool = False,
                 what: str = "output") -> Path:
    """The one output policy, applied before any work: the resolved path, or a JaxlmError
    naming why writing there could lose data. Also removes temporaries that killed jaxlm
    runs left beside it.

    A file output (kind None) may not be an existing folder, an input, or a file of an input
    folder's jaxlm output; a folder output (kind names its contents, e.g. "optimize")
    replaces only an empty folder or a jaxlm output of the same kind unless `force` (and
    atomic_dir keeps the files jaxlm did not write there), may not be or lie inside an
    input, nor hold one. Neither may be the working folder; the destination must be writable.
    """
    raw = Path(path)
    out = raw.resolve()
    if len(out.name.encode()) > _NAME_MAX or not out.name:
        raise JaxlmError(f"{what} {raw}: the name must be 1 to {_NAME_MAX} bytes long")
    if _inside(Path.cwd().resolve(), out):
        raise JaxlmError(f"{what} {raw}: is the working folder (or holds it); choose a new path")
    for source in (Path(i).resolve() for i in inputs):
        if out == source or (kind is not None and _inside(out, source)) \
                or (out.parent == source and out.name in [OUTPUT_MARK, *_manifest(source).get("files", [])]):
            raise JaxlmError(f"{what} {raw}: would overwrite the input {source}")
        if kind is not None and _inside(source, out):
            raise JaxlmError(f"{what} {raw}: the folder holds the input {source} and would be replaced")
    if kind is None and out.is_dir():
        raise JaxlmError(f"{what} {raw}: is a folder; give a file path")
    if kind is not None and out.exists():
        if not out.is_dir():
            raise JaxlmError(f"{what} {raw}: is a file; jaxlm writes a folder there and will not replace it")
        if any(out.iterdir()) and output_kind(out) != kind and not force:
            raise JaxlmError(f"{what} {raw}: is a folder that is not a jaxlm {kind} output (no {OUTPUT_MARK}); "
                             f"choose another path or pass --force to replace it")
    parent = out.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise JaxlmError(f"{what} {raw}: {parent} is not a folder")
    try:   # a real write: permissions alone say nothing for root or read-only file systems
        with held():
            fd, probe = tempfile.mkstemp(prefix=_temp_name(out), suffix=".tmp", dir=parent)
            os.close(fd)
            os.unlink(probe)
    except OSError as e:
        raise JaxlmError(f"{what} {raw}: cannot write in {parent} ({e.strerror})") from None
    for stale in _stale_temps(out):
        _remove(stale)
    return out


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux renameat2 RENAME_EXCHANGE); False where the
    system or file system cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to `path` on success.

    On any exception (KeyboardInterrupt included) the temporary file is removed and the
    target is left untouched; after an interrupt request nothing is renamed into place.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with held():   # a signal lands before the temporary exists or after `tmp` names it
            fd, name = tempfile.mkstemp(prefix=_temp_name(path), suffix=".tmp", dir=path.parent)
            os.close(fd)
            tmp = Path(name)
        tmp.chmod(0o666 & ~_UMASK)  # mkstemp makes 0600; outputs get the usual permissions
        yield tmp
        with commit(path, record=not _is_temporary(path.parent)):
            os.replace(tmp, path)
    finally:
        if tmp is not None:
            with held():
                tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, kind: str) -> Iterator[Path]:
    """Yield a temporary folder beside `path`; on success it replaces `path` in one atomic
    swap, so a reader sees the old folder or the new one, never neither. The new folder is
    marked (OUTPUT_MARK) as a jaxlm output of `kind` listing its files; whatever else the old
    folder held (files jaxlm did not write as that output: a user's notes, a render) is kept
    in the new one; the rest of the old one is removed after the swap. Callers check the
    destination first (check_output)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with held():
            tmp = Path(tempfile.mkdtemp(prefix=_temp_name(path), suffix=".tmp", dir=path.parent))
        tmp.chmod(0o777 & ~_UMASK)  # mkdtemp makes 0700; outputs get the usual permissions
        yield tmp
        files = sorted(p.name for p in tmp.iterdir())
        (tmp / OUTPUT_MARK).write_text(json.dumps({"kind": kind, "files": files}) + "\n")
        if path.is_dir():
            _keep_foreign(path, tmp)
        with commit(path):
            if not path.exists():
                os.rename(tmp, path)
            elif not _exchange(tmp, path):   # no atomic swap here: two renames
                old = path.with_name(f"{_temp_name(path)}old.tmp")
                os.rename(path, old)
                os.rename(tmp, path)
                _remove(old)
    finally:
        if tmp is not None:
            with held():
                _remove(tmp)    # after a swap, the old folder


def save_npz(path: str | os.PathLike, arrays: Mapping[str, object]) -> None:
    """Write an uncompressed .npz atomically. Values are converted with np.asarray."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **{k: np.asarray(v) for k, v in arrays.items()})


def write_json(path: str | os.PathLike, obj: object) -> None:
    """Write JSON atomically, indented for people to read."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n")


def load_npz(path: str | os.PathLike, required: Mapping[str, tuple]) -> dict[str, np.ndarray]:
    """Load an .npz and check that each required key exists with the given shape.

    `required` maps key -> shape spec, a tuple whose entries are ints (fixed) or None (any).
    Raises JaxlmError naming the file and the problem. All keys are loaded eagerly.
    """
    path = Path(path)
    if not path.is_file():
        raise JaxlmError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except Exception as e:  # zipfile, numpy's format reader and zlib raise many kinds
        raise JaxlmError(f"{path}: not a readable .npz file ({type(e).__name__}: {e})") from None
    for key, shape in required.items():
        if key not in data:
            raise JaxlmError(f"{path}: missing key '{key}'")
        arr = data[key]
        if len(arr.shape) != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
            raise JaxlmError(f"{path}: key '{key}' has shape {arr.shape}, expected {want}")
    return data


def check_finite(array: np.ndarray, what: str, chunk: int = 1 << 22) -> None:
    """Raise JaxlmError if `array` holds NaN or Inf, naming how many and the first row."""
    if array.size == 0:
        return
    flat = array.reshape(len(array), -1) if array.ndim else array.reshape(1, 1)
    for start in range(0, len(flat), chunk):
        bad = ~np.isfinite(flat[start:start + chunk]).all(axis=1)
        if bad.any():
            rows = np.flatnonzero(bad)
            total = sum(int((~np.isfinite(flat[s:s + chunk]).all(axis=1)).sum())
                        for s in range(start, len(flat), chunk))
            raise JaxlmError(f"{what} holds NaN or Inf in {total} rows (first: row {start + rows[0]})")
