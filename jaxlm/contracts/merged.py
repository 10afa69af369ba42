"""`Merged`: the merged.npz contract (group, merged, the rule's parameters, statistics)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import check_finite, load_npz, save_npz


@dataclass
class Merged:
    """Texels merged into groups.

    group int32 (N,): the row of `merged` each input texel belongs to; merged float32 (M, C):
    the group means; eps, abs_tol: the rule |x - m| <= eps·|m| + abs_tol they satisfy;
    stats: N, M, reduction, method, timings and counters (saved as JSON).
    """

    group: np.ndarray
    merged: np.ndarray
    eps: float
    abs_tol: float
    stats: dict = field(default_factory=dict)
    source: str = "merged data"

    @property
    def reduction(self) -> float:
        """1 - M / N (0 for no texels)."""
        return 1.0 - len(self.merged) / len(self.group) if len(self.group) else 0.0

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Merged":
        """Read and validate a merged.npz; JaxlmError naming the file and the problem."""
        data = load_npz(path, {"group": (None,), "merged": (None, None), "eps": (), "abs_tol": ()})
        try:
            stats = json.loads(str(data["stats_json"][()])) if "stats_json" in data else {}
        except ValueError as e:
            raise JaxlmError(f"{path}: 'stats_json' is not JSON ({e})") from None
        merged = cls(data["group"], data["merged"], _scalar(data, "eps", path), _scalar(data, "abs_tol", path),
                     stats if isinstance(stats, dict) else {}, source=str(path))
        merged.validate()
        return merged

    def save(self, path: str | os.PathLike) -> None:
        """Write merged.npz atomically: group, merged, eps, abs_tol, stats_json."""
        self.validate()
        save_npz(path, {"group": self.group, "merged": self.merged, "eps": np.float64(self.eps),
                        "abs_tol": np.float64(self.abs_tol), "stats_json": json.dumps(self.stats)})

    def validate(self, n_texels: int | None = None) -> None:
        """Raise JaxlmError unless group is int (N,) indexing every row of a finite float32
        merged (M, C), M <= N (and N == n_texels when given)."""
        where, group, merged = self.source, self.group, self.merged
        if group.ndim != 1 or not np.issubdtype(group.dtype, np.integer):
            raise JaxlmError(f"{where}: 'group' must be int (N,), got {group.dtype} {group.shape}")
        if merged.ndim != 2 or merged.dtype != np.float32:
            raise JaxlmError(f"{where}: 'merged' must be float32 (M, C), got {merged.dtype} {merged.shape}")
        if n_texels is not None and len(group) != n_texels:
            raise JaxlmError(f"{where}: 'group' has {len(group)} rows, the texels {n_texels}")
        if len(group) and (group.min() < 0 or group.max() >= len(merged)):
            raise JaxlmError(f"{where}: 'group' indexes rows outside 'merged' (M = {len(merged)})")
        if len(merged) > len(group) or (len(group) and not np.bincount(group, minlength=len(merged)).all()):
            raise JaxlmError(f"{where}: 'merged' has rows no texel belongs to")
        check_finite(merged, f"{where}: 'merged'")
        if not (np.isfinite(self.eps) and np.isfinite(self.abs_tol)) or self.eps < 0 or self.abs_tol < 0:
            raise JaxlmError(f"{where}: eps and abs_tol must be finite and >= 0, got {self.eps}, {self.abs_tol}")


def _scalar(data: dict, key: str, path) -> float:
    """A float scalar member, or a JaxlmError naming it."""
    try:
        return float(data[key])
    except (TypeError, ValueError):
        raise JaxlmError(f"{path}: '{key}' must be a number, got {data[key].dtype}") from None
