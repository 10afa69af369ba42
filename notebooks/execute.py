"""Run a research notebook top to bottom with nbclient and keep the executed copy.

    python notebooks/execute.py notebooks/accuracy_vs_time.ipynb --size full \
        -o notebooks/results/accuracy_vs_time.full.ipynb

At full size the notebooks read the benchmark data (jaxlm.studies.data.bench_data(), made by
`python -m benchmarks.data`). The full size is heavy: run it as `flock /tmp/jaxlm-heavy.lock python notebooks/execute.py ...`
(accuracy_vs_time takes the lock itself at full size: run that one without flock). The copy
records the size, the wall time, the git commit and the date in its metadata ("jaxlm_run").
The copy is written atomically; a failed run still writes it, up to the cell that failed (its
error shown), and exits 1.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from jaxlm.contracts.files import atomic_path


def execute(path: Path, size: str, timeout: float | None = None):
    """The notebook at `path` executed with JAXLM_NB_SIZE=size in its own folder; the run's
    figures in nb.metadata["jaxlm_run"]. Raises CellExecutionError (the notebook attached)."""
    nb = nbformat.read(path, as_version=4)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=path.parent,
                            capture_output=True, text=True).stdout.strip()
    old = os.environ.get("JAXLM_NB_SIZE")
    os.environ["JAXLM_NB_SIZE"] = size   # the kernel inherits it
    start = time.perf_counter()
    try:
        NotebookClient(nb, timeout=timeout, kernel_name="python3",
                       resources={"metadata": {"path": str(path.parent)}}).execute()
    except CellExecutionError as e:
        e.notebook = nb
        raise
    finally:
        if old is None:
            os.environ.pop("JAXLM_NB_SIZE")
        else:
            os.environ["JAXLM_NB_SIZE"] = old
        nb.metadata["jaxlm_run"] = {"size": size, "wall_s": round(time.perf_counter() - start, 1),
                                    "commit": commit,
                                    "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}
    return nb


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("notebook", type=Path)
    p.add_argument("--size", choices=("small", "full"), default="full", help="JAXLM_NB_SIZE")
    p.add_argument("-o", "--output", type=Path, required=True, help="the executed copy")
    p.add_argument("--timeout", type=float, default=None, help="seconds per cell (default: none)")
    args = p.parse_args()

    try:
        nb, failed = execute(args.notebook.resolve(), args.size, args.timeout), False
    except CellExecutionError as e:
        nb, failed = e.notebook, True
        print(str(e)[-2000:], file=sys.stderr)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.output) as tmp:
        nbformat.write(nb, tmp)
    print(f"{args.notebook}: {nb.metadata['jaxlm_run']['wall_s']:.0f} s at size {args.size} -> {args.output}"
          + (" (FAILED)" if failed else ""))
    return int(failed)


if __name__ == "__main__":
    sys.exit(main())
