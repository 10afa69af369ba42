"""Named pipeline stages: each one timed, reported in one line, and announced to a callback.

Bake, merge and optimize all run as stages through `Stages`, so a notebook gets the same
timings and hooks from each:

    stages = Stages("jaxlm optimize", log=print, on_stage=lambda name, s: ...)
    merged = stages.run("merge", merge, texels)       # or: with stages.stage("merge"): ...
    stages.seconds                                    # {"merge": 1.2, ...}
"""

from __future__ import annotations

import contextlib
import time
from typing import Callable, Iterator


class Stages:
    """Times named stages. log(line) gets the lines the stages report (None: silent);
    on_stage(name, seconds) is called as each stage ends (a progress hook for notebooks)."""

    def __init__(self, prefix: str = "", log: Callable[[str], None] | None = None,
                 on_stage: Callable[[str, float], None] | None = None):
        self.prefix = f"{prefix}: " if prefix else ""
        self.log = log
        self.on_stage = on_stage
        self.seconds: dict[str, float] = {}
        self.start = time.perf_counter()

    def say(self, line: str) -> None:
        """Report one line (with the prefix) to `log`."""
        if self.log is not None:
            self.log(f"{self.prefix}{line}")

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the body as stage `name` (summed if the name repeats)."""
        start = time.perf_counter()
        yield
        elapsed = time.perf_counter() - start
        self.seconds[name] = self.seconds.get(name, 0.0) + elapsed
        if self.on_stage is not None:
            self.on_stage(name, elapsed)

    def run(self, name: str, fn, *args, **kwargs):
        """fn(*args, **kwargs) timed as stage `name`; returns its result."""
        with self.stage(name):
            return fn(*args, **kwargs)

    def total(self) -> float:
        """Seconds since the Stages began."""
        return time.perf_counter() - self.start
