"""Benchmark `jaxlm optimize`: layouts identity / sorted / optimized / blocks on real bakes.

The headline is the resident bytes a game pays, BC payload plus the indirection, with hq and
lq resident (ten maps) and with one config resident (five maps), against identity's; the
payload alone stays as a detail column. A layout the command's fallback replaced (it lost to
identity on both one-config bytes and error) is shown as "asked → shipped".

Each run is a child process `python -m jaxlm optimize BAKED -o OUT --layout L -q`, timed
wall-clock, with its peak memory from os.wait4 (ru_maxrss of that child alone); the numbers
per stage come from its report.json. With --steps the block stage is also run in this
process step by step, BC-encoding (jaxlm.studies.bc_blocks.lighting_rmsle) the eight lighting
maps after each step to show the real error each step removes, next to the surrogate and the time.

Run from the repository root, on baked.npz files, the monastery bakes of the benchmark data
(--monastery SIZE: jaxlm.studies.data.monastery_bake; `python -m benchmarks.data` makes them)
or a synthetic bake:

  flock /tmp/jaxlm-heavy.lock python -m benchmarks.optimize --monastery 1024 --steps
  flock /tmp/jaxlm-heavy.lock python -m benchmarks.optimize --monastery 3500
  flock /tmp/jaxlm-heavy.lock python -m benchmarks.optimize --synthetic 12000000 --layouts optimized
  flock /tmp/jaxlm-heavy.lock python -m benchmarks.optimize --monastery 1024 --layouts auto --baseline REV

With --baseline REV, each layout is run by revision REV's code and by this tree's instead
(old against new: wall time, peak memory, and whether they wrote the same files).

Goals (issue 4): optimized mean RMSLE over the eight lighting maps <= identity's at <= 62 % of
its BC bytes (payload only, as the issue set it; the line also gives the totals); the full
optimize on 12 M texels <= 5 min on 2 cores and <= 8 GB peak.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.baseline import alternated, baseline_tree
from jaxlm.contracts.baked import Baked
from jaxlm.studies.bc_blocks import lighting_rmsle
from jaxlm.studies.data import monastery_bake

LAYOUTS = ("identity", "sorted", "optimized", "blocks", "auto")   # auto: the default choice (report.json "choice")
WARM_UP_TEXELS = 20_000   # --baseline: the synthetic bake each tree runs once first, untimed


def run_child(baked: Path, out: Path, layout: str, seed: int, tree: Path | None = None,
              flags=()) -> tuple[float, float, dict]:
    """(wall s, peak RSS GB, report) of one `jaxlm optimize` child process (with the extra
    command-line flags), by this tree's code or (tree) by a --baseline worktree's."""
    cmd = [sys.executable, "-m", "jaxlm", "optimize", str(Path(baked).resolve()), "-o", str(Path(out).resolve()),
           "--layout", layout, "--seed", str(seed), "-q", *flags]
    t = time.perf_counter()
    child = subprocess.Popen(cmd, env=dict(os.environ, PYTHONPATH=str(tree)) if tree else None, cwd=tree)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - t
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode:
        raise SystemExit(f"{' '.join(cmd)} exited {child.returncode}")
    return wall, usage.ru_maxrss / 2**20, json.loads((out / "report.json").read_text())


def layout_table(baked: Path, repeats: int, seed: int, layouts=LAYOUTS, flags=()) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="jaxlm-bench-") as tmp:
        for layout in layouts:
            runs = [run_child(baked, Path(tmp) / layout, layout, seed, flags=flags) for _ in range(repeats)]
            walls = [r[0] for r in runs]
            report = runs[-1][2]
            rows.append({"layout": layout, "wall": statistics.median(walls), "peak_gb": max(r[1] for r in runs),
                         "report": report})
            # One line per finished layout, in case a long run is cut short before the table.
            print(f"done {layout} (shipped {report['layout']}): wall {rows[-1]['wall']:.1f} s, peak "
                  f"{rows[-1]['peak_gb']:.2f} GB, M {report['M']:,}, bytes {report['bytes']['total_both']:,} hq+lq / "
                  f"{report['bytes']['total_one']:,} one config (BC payload {report['bytes']['bc']:,}), mean lighting RMSLE "
                  f"{report['mean_rmsle_lighting']:.5f}, stages {json.dumps({k: round(v, 1) for k, v in report['times_s'].items()})}",
                  flush=True)
    return rows


def old_new_table(baked: Path, repeats: int, seed: int, layouts, tree: Path, flags=()) -> None:
    """Each layout run by the baseline tree's code and this tree's, alternated (--baseline):
    median wall time and peak memory per side, their ratios, the encode stage's seconds, the
    errors (mean lighting RMSLE, worst map / mean, shaded error) and bytes (one config
    resident) each wrote, and whether the two wrote the same files (every OUT file but
    report.json, byte for byte)."""
    print(f"\n## old against new: {baked.name} (old: the --baseline revision, new: this tree; "
          f"{repeats} runs each, alternated; medians)")
    print("| layout | old wall s | new wall s | new / old | old peak GB | new peak GB | new / old | encode s old → new "
          "| mean RMSLE old → new | worst/mean old → new | shaded error old → new | bytes one config old → new "
          "| shipped old → new | same files |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="jaxlm-bench-") as tmp:
        for layout in layouts:
            runs = {tree: [], None: []}
            for side in alternated(tree, None, repeats):
                out = Path(tmp) / f"{layout}_{'old' if side else 'new'}"
                runs[side].append(run_child(baked, out, layout, seed, side, flags))
                print(f"done {layout} ({'old' if side else 'new'}): {runs[side][-1][0]:.1f} s, "
                      f"{runs[side][-1][1]:.2f} GB", flush=True)
            wall = {k: statistics.median(r[0] for r in v) for k, v in runs.items()}
            peak = {k: statistics.median(r[1] for r in v) for k, v in runs.items()}
            files = sorted(f.name for f in (Path(tmp) / f"{layout}_new").iterdir() if f.name != "report.json")
            same = all((Path(tmp) / f"{layout}_old" / f).read_bytes() == (Path(tmp) / f"{layout}_new" / f).read_bytes()
                       for f in files)
            old, new = runs[tree][-1][2], runs[None][-1][2]
            pair = lambda f: f"{f(old)} → {f(new)}"  # noqa: E731
            print(f"| {layout} | {wall[tree]:.1f} | {wall[None]:.1f} | {wall[None] / wall[tree]:.2f}x "
                  f"| {peak[tree]:.2f} | {peak[None]:.2f} | {peak[None] / peak[tree]:.2f}x "
                  f"| {pair(lambda r: format(r['times_s']['encode'], '.1f'))} "
                  f"| {pair(lambda r: format(r['mean_rmsle_lighting'], '.5f'))} "
                  f"| {pair(lambda r: format(r['worst_vs_mean_lighting'], '.2f'))} "
                  f"| {pair(lambda r: format(r['shaded_dlog2']['max'], '.5f'))} "
                  f"| {pair(lambda r: format(r['bytes']['total_one'], ','))} "
                  f"| {pair(lambda r: r['layout'])} | {'yes' if same else 'no'} |", flush=True)


def print_layouts(name: str, rows: list[dict]) -> None:
    ident = next((r for r in rows if r["layout"] == "identity"), rows[0])["report"]
    rep0 = rows[0]["report"]
    print(f"\n## {name}: N = {rep0['N']:,} texels, baked atlas {rep0['baked_atlas_size']}, "
          f"raw float32 {rep0['bytes']['raw_float32'] / 2**20:.1f} MiB")
    head = ("| layout | M | atlas | bytes hq+lq | vs identity | bytes one config | vs identity | BC payload "
            "| indirection | mean RMSLE (8 lighting) | vs identity | worst map / mean | max rel err | merge s | blocks s | encode s "
            "| errors s | write s | wall s | peak GB |")
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for r in rows:
        rep, t, b = r["report"], r["report"]["times_s"], r["report"]["bytes"]
        shipped = r["layout"] if rep["layout"] == r["layout"] else f"{r['layout']} → {rep['layout']}"
        print(f"| {shipped} | {rep['M']:,} | {rep['atlas_size'][0]}x{rep['atlas_size'][1]} "
              f"| {b['total_both']:,} | {b['total_vs_identity_both']:.1%} | {b['total_one']:,} "
              f"| {b['total_vs_identity_one']:.1%} | {b['bc']:,} | {b['indirection']:,} "
              f"| {rep['mean_rmsle_lighting']:.5f} | {rep['mean_rmsle_lighting'] / ident['mean_rmsle_lighting']:.2f}x "
              f"| {rep['worst_map_lighting']} {rep['worst_vs_mean_lighting']:.2f}x "
              f"| {rep['max_rel_err_lighting']:.3g} | {t['merge']:.1f} | {t['blocks']:.1f} | {t['encode']:.1f} "
              f"| {t['decode_errors']:.1f} | {t['write']:.1f} | {r['wall']:.1f} | {r['peak_gb']:.2f} |")
    auto = next((r for r in rows if r["layout"] == "auto"), None)
    if auto is not None:
        c = auto["report"]["choice"]
        print(f"auto chose {c['chosen']} ({c['rule']}, resident: {c['resident']}); candidates: "
              + ", ".join(f"{k['name']} {k['total_' + c['resident']]:,}" if k["merged"] else f"{k['name']} not merged"
                         for k in c["candidates"]))
    opt = next((r for r in rows if r["layout"] == "optimized"), None)
    if auto is not None and auto["report"]["N"] >= 10_000_000:
        print(f"goal 12 M texels <= 300 s and <= 8 GB (default, auto): "
              f"{'met' if auto['wall'] <= 300 and auto['peak_gb'] <= 8 else 'NOT met'} "
              f"({auto['wall']:.0f} s, {auto['peak_gb']:.2f} GB)")
    if opt is None:
        return
    o = opt["report"]
    if ident["layout"] == "identity":
        ratio = o["bytes"]["bc"] / ident["bytes"]["bc"]
        print(f"goal RMSLE <= identity at <= 62 % bytes (payload only): "
              f"{'met' if o['mean_rmsle_lighting'] <= ident['mean_rmsle_lighting'] and ratio <= 0.62 else 'NOT met'} "
              f"({o['mean_rmsle_lighting']:.5f} vs {ident['mean_rmsle_lighting']:.5f} at {ratio:.1%} of the payload; "
              f"with the indirection {o['bytes']['total_vs_identity_both']:.1%} of identity's bytes with hq+lq resident, "
              f"{o['bytes']['total_vs_identity_one']:.1%} with one config; shipped {o['layout']})")
    if o["N"] >= 10_000_000:
        print(f"goal 12 M texels <= 300 s and <= 8 GB: {'met' if opt['wall'] <= 300 and opt['peak_gb'] <= 8 else 'NOT met'} "
              f"({opt['wall']:.0f} s, {opt['peak_gb']:.2f} GB)")


def step_table(baked_path: Path, seed: int) -> None:
    """The block stage step by step: surrogate, real BC error and time after each step."""
    import jaxlm.merging
    from jaxlm.blocks import partition, surrogate
    from jaxlm.blocks.layout import zorder
    from jaxlm.blocks.refine import passes_for, refine_pass

    baked = Baked.load(baked_path)
    texels = baked.texels
    result = jaxlm.merging.merge(texels, seed=seed, progress=False)
    group, merged = np.asarray(result.group), np.asarray(result.merged)
    m = len(merged)
    first = np.empty(m, np.int64)
    first[group[::-1]] = np.arange(len(group) - 1, -1, -1)
    features = surrogate.error_space(merged)
    print(f"\n## block steps on {baked_path.name}: M = {m:,} merged texels")
    print("| step | time s | surrogate | mean RMSLE (8 lighting, real BC6H) |")
    print("|---|---|---|---|")

    def row(name, seconds, order):
        print(f"| {name} | {seconds:.2f} | {surrogate.total_cost(features, order):.2f} "
              f"| {lighting_rmsle(merged, texels, group, order):.5f} |", flush=True)

    row("sorted (group order)", 0.0, partition.pad_order(np.arange(m)))
    t = time.perf_counter()
    spatial = partition.pad_order(zorder(baked.texel_xy[first]))
    row("start: z-order of baked pixel", time.perf_counter() - t, spatial)
    t = time.perf_counter()
    tree = partition.pad_order(partition.median_split_order(partition.principal_components(features), progress=False))
    row("start: principal-axis median tree", time.perf_counter() - t, tree)
    start = min((spatial, tree), key=lambda o: surrogate.total_cost(features, o))
    order, done = start, []
    for distance, offset in passes_for(m // 16):
        order, st = refine_pass(features, order, m // 16, distance=distance, offset=offset)
        done.append(st)
        print(f"|   pass d={distance} o={offset}: {st.improved:,}/{st.pairs:,} pairs improved "
              f"| {st.seconds:.2f} | -{st.gain:.2f} | |")
    row("after refinement", sum(s.seconds for s in done), order)


def synthetic_baked(n: int, path: Path, seed: int) -> Path:
    """Write a synthetic baked.npz (jaxlm.merging.synthetic texels on a square raster) to path."""
    from jaxlm.merging.synthetic import lightmap_texels

    side = int(np.ceil(np.sqrt(n)))
    idx = np.arange(n)
    Baked(texels=lightmap_texels(n, seed=seed), texel_xy=np.stack([idx % side, idx // side], 1).astype(np.int32),
          atlas_size=np.array([side, side], np.int32), source="synthetic").save(path)
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("baked", nargs="*", type=Path, help="baked.npz files")
    p.add_argument("--monastery", type=int, nargs="+", default=[], metavar="SIZE",
                   help="also the monastery bakes of these sizes in the benchmark data")
    p.add_argument("--synthetic", type=int, default=0, metavar="N",
                   help="also a synthetic bake of N texels (jaxlm.merging.synthetic), e.g. 12000000 for the time goal")
    p.add_argument("--layouts", nargs="+", choices=LAYOUTS, default=list(LAYOUTS), help="layouts to run")
    p.add_argument("--repeats", type=int, default=1, help="runs per layout; the wall time is their median")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", action="store_true", help="also the block stage step by step (real BC error per step)")
    p.add_argument("--baseline", metavar="REV", help="instead of the layout table: each layout by the code of git "
                   "revision REV and by this tree's, --repeats runs each, alternated (after one untimed run of "
                   "each on a small synthetic bake, for numba's caches)")
    p.add_argument("--no-fallback", action="store_true",
                   help="pass --no-fallback: time the layout itself, not the identity and blocks checks of a loser")
    args = p.parse_args()
    flags = ("--no-fallback",) if args.no_fallback else ()
    print(f"# jaxlm optimize benchmark ({os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d %H:%M')})"
          + (f"; baseline {args.baseline}" if args.baseline else ""))
    with tempfile.TemporaryDirectory(prefix="jaxlm-bench-data-") as tmp, contextlib.ExitStack() as stack:
        paths = list(args.baked) + [monastery_bake(size) for size in args.monastery]
        if args.synthetic:
            paths.append(synthetic_baked(args.synthetic, Path(tmp) / f"synthetic_{args.synthetic}.npz", args.seed))
        if args.baseline:
            tree = stack.enter_context(baseline_tree(args.baseline))
            warm_up = synthetic_baked(WARM_UP_TEXELS, Path(tmp) / "warm_up.npz", args.seed)
            for side in (tree, None):
                run_child(warm_up, Path(tmp) / "warm_up", "auto", args.seed, side)
        for path in paths:
            if args.baseline:
                old_new_table(path, args.repeats, args.seed, args.layouts, tree, flags)
                continue
            print_layouts(path.name, layout_table(path, args.repeats, args.seed, args.layouts, flags))
            if args.steps:
                step_table(path, args.seed)


if __name__ == "__main__":
    main()
