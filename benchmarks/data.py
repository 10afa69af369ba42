"""Make the benchmark data: every data set the benchmarks and the full-size notebooks read.

Run from the repository root:
    python -m benchmarks.data [--sizes 512 900 ...] [--no-bake-noise] [--force]

It writes to jaxlm.studies.data.bench_data() ($JAXLM_BENCH_DATA, else .bench_data/ in the
repository, which git ignores):
- monastery_<size>.npz: benchmarks/scenes/monastery.json (the shared level beside the
  repository, ../shared/scenes/samurai_monastry.obj) baked at size², for each --sizes
  (default: all of MONASTERY_SIZES; 3500 and 4800 take long and need several GB);
- bake_noise.json: the rows of `python -m benchmarks.bake_noise` (its defaults: hours), read
  by notebooks/accuracy_vs_time.ipynb at full size; --no-bake-noise leaves it out.
A data set already there is kept unless --force.
"""

from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

from jaxlm.reference.scenes import MONASTERY_SCENE
from jaxlm.studies.data import BAKE_NOISE_ROWS, MONASTERY_SIZES, bench_data, monastery_bake


def bake_monastery(size: int, path: Path) -> None:
    """Bake MONASTERY_SCENE at size² (its other settings as the file says) and write baked.npz."""
    from jaxlm.baker.bake import bake
    from jaxlm.baker.io import write_baked

    write_baked(path, bake(str(MONASTERY_SCENE), resolution=size, progress=True, log=print))


def write_bake_noise_rows(path: Path) -> None:
    """Run benchmarks.bake_noise with its defaults, its rows written to `path`."""
    from benchmarks import bake_noise

    bake_noise.main(["--json", str(path)])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=list(MONASTERY_SIZES),
                   help="the monastery bakes to make (atlas sides)")
    p.add_argument("--bake-noise", action=argparse.BooleanOptionalAction, default=True,
                   help=f"also the rows of benchmarks.bake_noise ({BAKE_NOISE_ROWS})")
    p.add_argument("--force", action="store_true", help="remake data sets that exist")
    args = p.parse_args()

    jobs = [(monastery_bake(size), partial(bake_monastery, size)) for size in args.sizes]
    if args.bake_noise:
        jobs.append((bench_data() / BAKE_NOISE_ROWS, write_bake_noise_rows))
    for path, make in jobs:
        if path.exists() and not args.force:
            print(f"{path}: present (--force remakes it)")
            continue
        print(f"{path}: making it", flush=True)
        start = time.perf_counter()
        path.parent.mkdir(parents=True, exist_ok=True)
        make(path)
        print(f"{path}: made in {time.perf_counter() - start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
