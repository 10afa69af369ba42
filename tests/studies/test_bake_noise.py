"""jaxlm.studies.bake_noise: reading and plotting the rows of benchmarks/bake_noise.py."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from jaxlm.contracts.errors import JaxlmError
from jaxlm.studies import bake_noise as BN


def _row(scene, spp, denoise, merge, noise=(0.05, 0.1), bias=1.0):
    return dict(scene=scene, spp=spp, denoise=denoise, bake_s=spp / 10, denoise_s=0.1 * denoise,
                noise=list(noise) if noise else None, bias=bias, merge=merge, texels=100)


def test_series_reads_the_optional_error_column():
    rows = [_row("cornell", 16, True, 0.1), dict(_row("cornell", 64, True, 0.2), error=[0.02, 0.05])]
    assert np.isnan(BN.series(rows, "cornell", True)["error"][0])
    assert BN.series(rows, "cornell", True)["error"][1] == 0.02


def test_rows_come_per_scene_from_the_newest_file(tmp_path):
    old, new = tmp_path / "old.json", tmp_path / "new.json"
    old.write_text(json.dumps([_row("cornell", 16, False, 0.1), _row("monastery", 16, False, 0.2)]))
    new.write_text(json.dumps([_row("monastery", 16, False, 0.3),
                               _row("monastery", 64, True, 0.4, noise=None, bias=None)]))
    os.utime(old, (1, 1))
    rows, source = BN.read_rows([new, old])
    assert source == {"cornell": old, "monastery": new}
    assert [(r["scene"], r["merge"]) for r in rows] == [("cornell", 0.1), ("monastery", 0.3), ("monastery", 0.4)]
    s = BN.series(rows, "monastery", denoise=True)
    assert s["spp"].tolist() == [64] and np.isnan(s["noise"][0]) and np.isnan(s["bias"][0])
    assert BN.series(rows, "monastery", denoise=False)["noise_rms"].tolist() == [0.1]


@pytest.mark.parametrize("text", ["not json", '{"scene": "cornell"}', '[{"scene": "cornell", "spp": 16}]'])
def test_rows_reject_other_files(tmp_path, text):
    path = tmp_path / "rows.json"
    path.write_text(text)
    with pytest.raises(JaxlmError, match="rows.json"):
        BN.read_rows([path])


def test_format_row_fills_the_header_columns():
    line = BN.format_row(_row("cornell", 64, True, 0.25, noise=None, bias=None))
    assert line.count("|") == BN.HEADER.splitlines()[0].count("|")
    assert "  25.0% |" in line and "        - |         -" in line


def test_b_maps_are_the_18_basis_columns():
    assert len(BN.B_MAPS) == 18 and BN.B_MAPS[0] == 6 and BN.B_MAPS[-1] == 29
