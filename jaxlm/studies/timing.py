"""The benchmarks' timer: a warm-up call (JIT compilation is not run time), then the median."""

from __future__ import annotations

import time
from typing import Callable, TypeVar

import numpy as np

T = TypeVar("T")


def median_time(fn: Callable[[], T], repeats: int) -> tuple[float, T]:
    """(median wall seconds of `repeats` timed calls of fn(), the last call's result), after
    one untimed warm-up call."""
    fn()
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), result
