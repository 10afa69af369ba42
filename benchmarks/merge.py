"""Benchmark of the texel merges on real monastery bakes: reduction, time, peak memory, violations.

Run from the repository root:
    python -m benchmarks.merge [--data-dir DIR] [--repeats 3] [--skip-big]

DIR defaults to the benchmark data (jaxlm.studies.data.bench_data(): $JAXLM_BENCH_DATA, else
.bench_data/ in the repository; `python -m benchmarks.data` makes its bakes). Each (data set,
method) runs in its own subprocess (jaxlm.studies.merge_runs), so that its peak resident
memory (ru_maxrss) is its own; runs on 4 M+ texels take /tmp/jaxlm-heavy.lock first. Every
method of jaxlm.merging.METHODS meets on monastery_900 and monastery_1600 (215k and 1.04 M
texels); the 12 M goal is checked on monastery_4800 (13.3 M texels). Times are wall seconds:
"cold" is the first call (jit compilation included), "time" the median of the warm repeats.
"vs exact" is the reduction divided by the exact merge's on the same data. Methods:
- exact: the study's algorithm (the reference);
- fast: jaxlm's default fast merge;
- kmeans-exact: the study's fast method (kmeans++ clusters, exact merge per cluster);
- grid: the fast merge with buckets that are valid by construction (cell width <= 1 in u)
  instead of coarse buckets plus the rule: the alternative that lost.
Synthetic rows (jaxlm.merging.synthetic) are extra and labelled so.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from jaxlm.merging import METHODS
from jaxlm.studies.data import bench_data
from jaxlm.studies.merge_runs import run_config

GOAL_N, GOAL_SECONDS, GOAL_PEAK_RATIO = 12_000_000, 60.0, 4.0  # issue 3's goal for 12 M texels
EXACT_FIRST = ("exact", *(m for m in METHODS if m != "exact"))  # "vs exact" needs exact's row first
SLOW_METHODS = ("exact", "kmeans-exact")                          # run once: minutes per run


def configs(data: Path, big: bool, small: bool) -> list[tuple[str, str, int, tuple[str, ...]]]:
    """(label, data set spec, texel count hint, methods) of each row group whose data is in
    `data`: the small sets (every method) and the 12 M-texel ones (the fast merge only)."""
    rows = []
    if small:
        for name, n_hint in (("monastery_900", 215_000), ("monastery_1600", 1_050_000)):
            if (data / f"{name}.npz").is_file():
                rows.append((name, str(data / f"{name}.npz"), n_hint, EXACT_FIRST))
        rows.append(("synthetic 1M", "synthetic:1000000", 1_000_000, ("exact", "fast", "kmeans-exact")))
        if (data / "monastery_3500.npz").is_file():  # a light stand-in while the heavy lock is busy
            rows.append(("m3500[:2M]", f"{data / 'monastery_3500.npz'}@2000000", 2_000_000, ("fast",)))
    if big:
        for name, n_hint in (("monastery_4800", 13_000_000), ("monastery_3500", 6_500_000)):
            if (data / f"{name}.npz").is_file():
                rows.append((name, str(data / f"{name}.npz"), n_hint, ("fast",)))
        rows.append(("synthetic 12M", "synthetic:12000000", 12_000_000, ("fast",)))
    return rows


def print_goal(r: dict) -> None:
    """The 12 M goal line of a fast-merge row: <= GOAL_SECONDS, peak <= GOAL_PEAK_RATIO x input, valid."""
    ratio = r["peak_bytes"] / r["input_bytes"]
    met = r["time"] <= GOAL_SECONDS and ratio <= GOAL_PEAK_RATIO and r["violations"] == 0
    print(f"{'':<15} goal (>= 12 M texels: <= {GOAL_SECONDS:.0f} s, peak <= {GOAL_PEAK_RATIO:.0f}x input, "
          f"0 violations): {'met' if met else 'NOT met'} ({r['time']:.1f} s, {ratio:.2f}x, "
          f"{r['violations']} violations)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", type=Path, default=None, help="the bakes' folder (default: bench_data())")
    ap.add_argument("--repeats", type=int, default=3, help="runs per configuration (the first one is cold)")
    ap.add_argument("--skip-big", action="store_true", help="leave out the 12 M rows")
    ap.add_argument("--big-only", action="store_true", help="only the 12 M rows")
    args = ap.parse_args()
    header = (f"{'data':<15} {'N':>10} {'method':<13} {'M':>10} {'reduction':>9} {'vs exact':>8} "
              f"{'time s':>8} {'cold s':>8} {'peak GB':>8} {'peak/in':>8} {'viol':>5}")
    print(header)
    print("-" * len(header))
    for label, spec, n_hint, methods in configs(args.data_dir or bench_data(), not args.skip_big, not args.big_only):
        exact_reduction = None
        for method in methods:
            r = run_config(spec, method, 1 if method in SLOW_METHODS else args.repeats, n_hint)
            if "error" in r:
                print(f"{label:<15} {'':>10} {method:<13} error: {r['error']}")
                continue
            if method == "exact":
                exact_reduction = r["reduction"]
            vs = f"{r['reduction'] / exact_reduction:8.4f}" if exact_reduction else f"{'-':>8}"
            print(f"{label:<15} {r['N']:>10} {method:<13} {r['M']:>10} {100 * r['reduction']:8.2f}% {vs} "
                  f"{r['time']:8.2f} {r['cold']:8.2f} {r['peak_bytes'] / 1e9:8.2f} "
                  f"{r['peak_bytes'] / r['input_bytes']:8.2f} {r['violations']:>5}", flush=True)
            print(f"{'':<15} stages: {r['timings']}", flush=True)
            if method == "fast" and r["N"] >= GOAL_N and not label.startswith("synthetic"):
                print_goal(r)


if __name__ == "__main__":
    main()
