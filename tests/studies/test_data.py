"""jaxlm.studies.data: one place says where benchmark data lives."""

from __future__ import annotations

from pathlib import Path

from jaxlm.studies import data

REPOSITORY = Path(__file__).resolve().parents[2]


def test_bench_data_is_the_variable_else_the_repositorys_ignored_folder(monkeypatch, tmp_path):
    monkeypatch.delenv(data.BENCH_DATA_VARIABLE, raising=False)
    assert data.bench_data() == REPOSITORY / ".bench_data"
    assert "/.bench_data/" in (REPOSITORY / ".gitignore").read_text().splitlines()
    monkeypatch.setenv(data.BENCH_DATA_VARIABLE, str(tmp_path))
    assert data.monastery_bake(900) == tmp_path / "monastery_900.npz"


def test_a_missing_bake_names_the_command_that_makes_it(monkeypatch, tmp_path):
    monkeypatch.setenv(data.BENCH_DATA_VARIABLE, str(tmp_path))
    assert data.missing_bake(1024) == (f"{tmp_path / 'monastery_1024.npz'} not present: "
                                       "run `python -m benchmarks.data --sizes 1024` in the repository")
