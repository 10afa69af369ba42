"""`jaxlm merge baked.npz -o merged.npz`: group texels that satisfy the merge rule (jaxlm.merging)."""

from __future__ import annotations

from jaxlm.merging import DEFAULT_ABS_TOL, DEFAULT_EPS, DEFAULT_MAX_CLUSTER_SIZE, METHODS, merge_file
from jaxlm.merging.devices import DEFAULT_TIMEOUT_S, is_writer

METHOD_HELP = ("fast: jitted kmeans++ + bucketed rounds (default); exact: the study's reference algorithm "
               "(up to ~1 M texels); kmeans-exact: the study's fast method; grid: fast with buckets valid "
               "by construction (quicker, merges less)")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "merge", help="merge texels whose every channel is within eps of the group mean",
        description="Group the texels of a baked.npz so that every member x of a group with float64 "
                    "mean m satisfies |x_k - m_k| <= eps*|m_k| + abs_tol in every channel k, and write "
                    "merged.npz with `group` int32 (N,), `merged` float32 (M, 30), eps, abs_tol and "
                    "`stats_json` (timings per stage, N, M, reduction).")
    p.add_argument("baked", help="input baked.npz (texels float32 (N, 30))")
    p.add_argument("-o", "--output", required=True, help="output merged.npz (written atomically)")
    p.add_argument("--method", choices=METHODS, default="fast", help=METHOD_HELP)
    add_rule_options(p)
    p.add_argument("--max-cluster-size", type=int, default=DEFAULT_MAX_CLUSTER_SIZE,
                   help=f"largest kmeans++ cluster; bigger ones are split (default {DEFAULT_MAX_CLUSTER_SIZE})")
    g = p.add_argument_group(
        "several processes (jax.distributed)",
        "Run the same command once per process, each with its --process-id: every process reads the "
        "input, the clusters' work is spread over the JAX devices of all of them, process 0 writes "
        "the output. The processes must run the same software on the same kind of CPU.")
    g.add_argument("--coordinator", metavar="HOST:PORT",
                   help="address of process 0's coordination service (a free port on process 0's host)")
    g.add_argument("--num-processes", type=int, default=1, help="how many processes take part (default 1)")
    g.add_argument("--process-id", type=int, default=0, help="this process's index, 0 .. num-processes-1 (default 0)")
    g.add_argument("--coordinator-timeout", type=int, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"seconds to wait for the coordinator and the other processes (default {DEFAULT_TIMEOUT_S})")
    p.set_defaults(func=run)


def add_rule_options(p) -> None:
    """--eps, --abs-tol and --seed, shared by `jaxlm merge` and `jaxlm optimize`."""
    p.add_argument("--eps", type=float, default=DEFAULT_EPS,
                   help=f"relative tolerance of the merge rule, 0 < eps < 1 (default {DEFAULT_EPS})")
    p.add_argument("--abs-tol", type=float, default=DEFAULT_ABS_TOL,
                   help=f"absolute floor near zero, >= 0 (default {DEFAULT_ABS_TOL}; 0 gives the study's "
                        "pure relative rule)")
    p.add_argument("--seed", type=int, default=0, help="seed of the merge's random choices (default 0)")


def run(args) -> int:
    from jaxlm.cli import echo
    from jaxlm.contracts.files import check_output

    check_output(args.output, inputs=[args.baked], what="-o")
    result = merge_file(args.baked, args.output, method=args.method, eps=args.eps, abs_tol=args.abs_tol,
                        seed=args.seed, max_cluster_size=args.max_cluster_size, coordinator=args.coordinator,
                        num_processes=args.num_processes, process_id=args.process_id,
                        coordinator_timeout_s=args.coordinator_timeout, progress=True)
    if not is_writer():
        return 0
    stats = result.stats
    echo(f"N = {stats['N']}, M = {stats['M']}, reduction = {100 * stats['reduction']:.2f} % "
         f"({args.method}, eps = {stats['eps']}, abs_tol = {stats['abs_tol']})")
    for stage, seconds in stats["timings"].items():
        echo(f"  {stage:>10}: {seconds:8.2f} s")
    echo(f"wrote {args.output}")
    return 0
