"""The README's Python snippet runs as written, and the CLI calls the same library functions."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def python_snippet() -> str:
    """The ```python block under the README's "From Python" paragraph."""
    text = README.read_text()
    start = text.index("**From Python**")
    return re.search(r"```python\n(.*?)```", text[start:], re.S).group(1)


def test_readme_python_snippet_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    names: dict = {}
    exec(compile(python_snippet(), str(README), "exec"), names)
    image = names["image"]
    assert image.dtype == np.uint8 and image.shape == (256, 256, 3) and image.std() > 0
    assert (tmp_path / "out/py/baked.npz").is_file() and (tmp_path / "out/py/cornell/report.json").is_file()
    assert "texels merge into" in capsys.readouterr().out


def test_the_cli_calls_the_public_functions():
    """jaxlm.bake/merge/optimize/verify/render are the functions the commands run."""
    import inspect

    import jaxlm
    from jaxlm.cli import bake, optimize, render, verify
    from jaxlm.merging import merge_file

    assert "bake(" in inspect.getsource(bake.run) and jaxlm.bake.__module__ == "jaxlm.baker.bake"
    assert "optimize_file(" in inspect.getsource(optimize.run)
    assert "optimize(" in inspect.getsource(__import__("jaxlm.pipeline", fromlist=["x"]).optimize_file)
    assert "merge(" in inspect.getsource(merge_file)
    assert "verify(" in inspect.getsource(verify.run) and "render(" in inspect.getsource(render.run)
