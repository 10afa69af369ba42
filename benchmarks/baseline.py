"""Old against new in one run: a benchmark's children run by the code of a git revision (a
temporary worktree) and by this tree's, alternated so that drift on the machine falls on both."""

from __future__ import annotations

import contextlib
import subprocess
import tempfile
from pathlib import Path


@contextlib.contextmanager
def baseline_tree(revision: str):
    """A temporary git worktree of `revision` (removed afterwards), importable as jaxlm with
    PYTHONPATH=tree: pyproject maps jaxlm.baker to bake/, so jaxlm/baker links there."""
    root = Path(__file__).resolve().parents[1]
    tree = Path(tempfile.mkdtemp(prefix="jaxlm-baseline-")) / "tree"
    subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", "--quiet", str(tree),
                    revision], check=True)
    try:
        (tree / "jaxlm" / "baker").symlink_to("../bake")
        yield tree
    finally:
        subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(tree)],
                       check=False)
        with contextlib.suppress(OSError):
            tree.parent.rmdir()


def alternated(old, new, repeats: int) -> list:
    """old, new, new, old, old, new, ...: 2 x repeats runs, each side first as often as second."""
    return [(old, new)[(k + 1) // 2 % 2] for k in range(2 * repeats)]
