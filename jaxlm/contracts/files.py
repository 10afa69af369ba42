"""Atomic writes and validated npz reads.

Every output goes to a temporary file beside its target and is renamed into place only when
complete, so an interrupted run never leaves a half-written file.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator, Mapping

import numpy as np

from jaxlm.contracts.errors import JaxlmError

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it to `path` on success.

    On any exception (KeyboardInterrupt included) the temporary file is removed and the
    target is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    tmp.chmod(0o666 & ~_UMASK)  # mkstemp makes 0600; outputs get the usual permissions
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder beside `path`; it replaces `path` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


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
