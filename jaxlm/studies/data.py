"""The data the benchmarks and notebooks read, and where it lives.

`bench_data()` is the one place that says where: the folder named by the environment variable
JAXLM_BENCH_DATA, else `.bench_data/` in the repository this package runs from (git ignores
it). `python -m benchmarks.data` (run from the repository root) makes every data set there:
the monastery bakes `monastery_<size>.npz` for the sizes of MONASTERY_SIZES and the rows of
benchmarks/bake_noise.py (BAKE_NOISE_ROWS).
"""

from __future__ import annotations

import os
from pathlib import Path

from jaxlm.reference.scenes import REPOSITORY

BENCH_DATA_VARIABLE = "JAXLM_BENCH_DATA"
DEFAULT_BENCH_DATA = REPOSITORY / ".bench_data"
# Atlas sides of the monastery bakes that benchmarks, notebooks or tests read.
MONASTERY_SIZES = (512, 900, 1024, 1600, 3500, 4800)
BAKE_NOISE_ROWS = "bake_noise.json"   # benchmarks/bake_noise.py --json, read by accuracy_vs_time


def bench_data() -> Path:
    """The benchmark data folder: $JAXLM_BENCH_DATA, else DEFAULT_BENCH_DATA."""
    return Path(os.environ.get(BENCH_DATA_VARIABLE) or DEFAULT_BENCH_DATA)


def monastery_bake(size: int) -> Path:
    """bench_data()/monastery_<size>.npz: the monastery scene baked at size² (it may be absent)."""
    return bench_data() / f"monastery_{size}.npz"


def make_command(size: int | None = None) -> str:
    """The command that makes the monastery bake of `size` (None: every data set)."""
    return "python -m benchmarks.data" + ("" if size is None else f" --sizes {size}")


def missing_bake(size: int) -> str:
    """The message for an absent monastery bake: its path and the command that makes it."""
    return f"{monastery_bake(size)} not present: run `{make_command(size)}` in the repository"
