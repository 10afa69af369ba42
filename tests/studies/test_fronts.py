"""jaxlm.tradeoffs: the helpers of the accuracy-vs-time notebook (the notebook test runs the rest)."""

from __future__ import annotations

import numpy as np
import pytest

from jaxlm import tradeoffs as T
from synthetic_baked import synthetic_baked


def test_pareto_keeps_only_undominated_points_fastest_first():
    p = lambda s, v: T.Point("x", f"{s},{v}", s, v)  # noqa: E731
    points = [p(3, 0.5), p(1, 0.2), p(2, 0.1), p(4, 0.6), p(5, 0.55)]
    assert [q.setting for q in T.pareto(points, higher_is_better=True)] == ["1,0.2", "3,0.5", "4,0.6"]
    assert [q.setting for q in T.pareto(points, higher_is_better=False)] == ["1,0.2", "2,0.1"]


@pytest.mark.slow
def test_bc6h_front_scores_the_benchmarks_blocks(tmp_path):
    from jaxlm.io import save_npz

    path = tmp_path / "baked.npz"
    save_npz(path, synthetic_baked(chart=8, pad=0))
    settings = {k: T.BC6H_SETTINGS[k] for k in ("PCA endpoints only", "LS + 2 polish rounds")}
    points, source = T.bc6h_front(path, 64, settings, repeats=1)
    assert "8 lighting maps" in source and [p.setting for p in points] == list(settings)
    assert all(p.seconds > 0 and 0 < p.value < 0.1 for p in points)
    assert points[1].value <= points[0].value          # polish never loses to bare PCA endpoints


def test_benchmark_modules_load():
    assert callable(T.load_benchmark("merge").run_config)
    assert callable(T.load_benchmark("optimize").lighting_rmsle)
    assert callable(T.load_benchmark("bc6h").lighting_blocks)
    assert callable(T.load_benchmark("bake_noise").run_scene)


def _bake_noise_row(scene, spp, denoise, merge, noise=(0.05, 0.1), bias=1.0):
    return dict(scene=scene, spp=spp, denoise=denoise, bake_s=spp / 10, denoise_s=0.1 * denoise,
                noise=list(noise) if noise else None, bias=bias, merge=merge, texels=100)


def test_bake_noise_series_reads_the_optional_error_column():
    rows = [_bake_noise_row("cornell", 16, True, 0.1),
            dict(_bake_noise_row("cornell", 64, True, 0.2), error=[0.02, 0.05])]
    assert np.isnan(T.bake_noise_series(rows, "cornell", True)["error"][0])
    assert T.bake_noise_series(rows, "cornell", True)["error"][1] == 0.02


def test_bake_noise_rows_come_per_scene_from_the_newest_file(tmp_path):
    import json
    import os

    old, new = tmp_path / "old.json", tmp_path / "new.json"
    old.write_text(json.dumps([_bake_noise_row("cornell", 16, False, 0.1),
                               _bake_noise_row("monastery", 16, False, 0.2)]))
    new.write_text(json.dumps([_bake_noise_row("monastery", 16, False, 0.3),
                               _bake_noise_row("monastery", 64, True, 0.4, noise=None, bias=None)]))
    os.utime(old, (1, 1))
    rows, source = T.read_bake_noise_rows([new, old])
    assert source == {"cornell": old, "monastery": new}
    assert [(r["scene"], r["merge"]) for r in rows] == [("cornell", 0.1), ("monastery", 0.3), ("monastery", 0.4)]
    s = T.bake_noise_series(rows, "monastery", denoise=True)
    assert s["spp"].tolist() == [64] and np.isnan(s["noise"][0]) and np.isnan(s["bias"][0])
    assert T.bake_noise_series(rows, "monastery", denoise=False)["noise_rms"].tolist() == [0.1]


@pytest.mark.parametrize("text", ["not json", '{"scene": "cornell"}', '[{"scene": "cornell", "spp": 16}]'])
def test_bake_noise_rows_reject_other_files(tmp_path, text):
    from jaxlm.errors import JaxlmError

    path = tmp_path / "rows.json"
    path.write_text(text)
    with pytest.raises(JaxlmError, match="rows.json"):
        T.read_bake_noise_rows([path])
