"""Measurements behind the notebooks and benchmarks, as tested library code (no figure typed by
hand):

- data: where benchmark data lives (`bench_data()`, $JAXLM_BENCH_DATA) and what is there;
- bakes: the bakes the notebooks study and their cameras;
- cells: statistics of 4×4 atlas cells, the merge-criteria study (notebooks/merge_criteria);
- view_error: per-pixel differences between two renders;
- merge_sweep: a merge at several settings against reduction, time and view error;
- bake_noise: GI bakes at several sample counts against noise, bias and merge reduction;
- merge_runs: one merge configuration timed in its own process (benchmarks/merge.py);
- bc_blocks: a bake's 4×4 blocks and the BC6H error of a block order;
- timing: the benchmarks' timer;
- fronts: accuracy against time per stage (notebooks/accuracy_vs_time).
"""
