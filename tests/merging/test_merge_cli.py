"""`jaxlm merge`: output contract, and one clear error with nothing written for bad input."""

import json

import numpy as np
import pytest

from jaxlm.cli import main
from jaxlm.contracts.files import save_npz
from jaxlm.merging import criterion
from jaxlm.merging.synthetic import lightmap_texels


def baked(path, texels, **extra):
    arrays = dict(texels=texels, texel_xy=np.zeros((len(texels), 2), np.int32), atlas_size=np.array([64, 64], np.int32))
    arrays.update(extra)
    save_npz(path, arrays)
    return str(path)


@pytest.mark.parametrize("method", ["fast", "exact"])
def test_writes_the_contract(tmp_path, capsys, method):
    texels = lightmap_texels(2000, seed=2, chart_texels=400)
    out = tmp_path / "merged.npz"
    assert main(["merge", baked(tmp_path / "b.npz", texels), "-o", str(out), "--method", method, "--seed", "4"]) == 0
    with np.load(out) as f:
        group, merged = f["group"], f["merged"]
        assert group.dtype == np.int32 and group.shape == (2000,)
        assert merged.dtype == np.float32 and merged.shape[1] == 30
        assert float(f["eps"]) == 0.01 and float(f["abs_tol"]) == criterion.DEFAULT_ABS_TOL
        stats = json.loads(str(f["stats_json"]))
    assert stats["N"] == 2000 and stats["M"] == len(merged) and "total" in stats["timings"]
    assert not criterion.validate(texels, group, 0.01, criterion.DEFAULT_ABS_TOL, merged=merged)
    printed = capsys.readouterr().out
    assert "N = 2000" in printed and f"M = {len(merged)}" in printed and "reduction" in printed


def test_pure_rule_option(tmp_path):
    texels = lightmap_texels(500, seed=1, chart_texels=100)
    out = tmp_path / "m.npz"
    assert main(["merge", baked(tmp_path / "b.npz", texels), "-o", str(out), "--abs-tol", "0", "--eps", "0.02"]) == 0
    with np.load(out) as f:
        assert float(f["abs_tol"]) == 0.0
        assert not criterion.validate(texels, f["group"], 0.02, 0.0, merged=f["merged"])


def bad_inputs(tmp_path):
    good = lightmap_texels(50, seed=0)
    nan = good.copy()
    nan[3, 4] = np.nan
    inf = good.copy()
    inf[7, 0] = np.inf
    (tmp_path / "garbage.npz").write_bytes(b"not a zip file")
    missing = tmp_path / "missing_key.npz"
    save_npz(missing, dict(other=good))
    return {
        "nan": ([baked(tmp_path / "nan.npz", nan)], "NaN"),
        "inf": ([baked(tmp_path / "inf.npz", inf)], "NaN or Inf"),
        "shape": ([baked(tmp_path / "shape.npz", good[:, :29], texel_xy=np.zeros((50, 2), np.int32))], "shape"),
        "missing_key": ([str(missing)], "missing key"),
        "unreadable": ([str(tmp_path / "garbage.npz")], "not a readable"),
        "no_file": ([str(tmp_path / "nowhere.npz")], "no such file"),
        "eps0": ([baked(tmp_path / "e0.npz", good), "--eps", "0"], "eps"),
        "eps1": ([baked(tmp_path / "e1.npz", good), "--eps", "1"], "eps"),
        "abs_tol": ([baked(tmp_path / "t.npz", good), "--abs-tol", "-1"], "abs_tol"),
        "cluster": ([baked(tmp_path / "c.npz", good), "--max-cluster-size", "0"], "max_cluster_size"),
    }


@pytest.mark.parametrize("case", ["nan", "inf", "shape", "missing_key", "unreadable", "no_file",
                                  "eps0", "eps1", "abs_tol", "cluster"])
def test_bad_input_one_error_nothing_written(tmp_path, capsys, case):
    args, message = bad_inputs(tmp_path)[case]
    out = tmp_path / "out" / "merged.npz"
    assert main(["merge", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxlm merge: error:") and message in err[0]
    assert not out.exists()
    assert not out.parent.exists() or not any(out.parent.iterdir())  # no temporary left behind
