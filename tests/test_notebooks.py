"""The research notebooks run top to bottom on small data (JAXLM_NB_SIZE=small), as in CI.

At full size they run by hand (notebooks/execute.py, or any Jupyter front end with
JAXLM_NB_SIZE unset or =full); the executed copies live in notebooks/results/. The notebooks
are kept in git without outputs.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ("merge_criteria.ipynb", "accuracy_vs_time.ipynb")


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stored_without_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)
    assert any("parameters" in c.metadata.get("tags", []) for c in code)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_on_small_data(name, tmp_path):
    """notebooks/execute.py, as run by hand, at small size: every cell runs without error."""
    executed = tmp_path / name
    run = subprocess.run([sys.executable, str(NOTEBOOKS / "execute.py"), str(NOTEBOOKS / name),
                          "--size", "small", "--timeout", "300", "-o", str(executed)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    nb = nbformat.read(executed, as_version=4)
    assert nb.metadata["jaxlm_run"]["size"] == "small"
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]
    assert not errors
    # Every figure cell drew something: the notebook's point is its pictures.
    assert sum(o.output_type == "display_data" and "image/png" in o.get("data", {})
               for c in nb.cells if c.cell_type == "code" for o in c.outputs) >= 3


@pytest.mark.parametrize("name", NAMES)
def test_full_size_copy_ran_to_the_end(name):
    """notebooks/results/ keeps the executed full-size copies for reading: each ran every cell."""
    path = NOTEBOOKS / "results" / name.replace(".ipynb", ".full.ipynb")
    if not path.is_file():
        pytest.skip(f"{path.name} not committed yet")
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert nb.metadata["jaxlm_run"]["size"] == "full"
    assert all(c.execution_count is not None for c in code)
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]
