"""Shared inputs of the fault-injection suite: one tiny real Cornell bake (with its EXR maps)
and its optimize output, made once per session through the CLI; every test copies what it
needs into its own folder and runs there (the working folder)."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from robustness_helpers import BAKE_FAST, MARK, OUT_FILES


@dataclass
class Cornell:
    baked: Path          # baked.npz (555 texels, 32x32, with the mesh)
    exr: Path            # its --exr folder
    out: Path            # `jaxlm optimize baked.npz -o out`
    arrays: dict         # baked.npz's members
    out_files: tuple     # what OUT's manifest lists (the ten DDS, optimized.npz, report.json, ...)

    def copy_baked(self, dest: Path) -> Path:
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(self.baked, dest)
        return dest

    def copy_out(self, dest: Path) -> Path:
        shutil.copytree(self.out, dest)
        return dest

    def copy_exr(self, dest: Path) -> Path:
        shutil.copytree(self.exr, dest)
        return dest


@pytest.fixture(scope="session")
def cornell(tmp_path_factory) -> Cornell:
    from jaxlm.cli import main

    root = tmp_path_factory.mktemp("cornell")
    baked, exr, out = root / "baked.npz", root / "exr", root / "out"
    assert main(["bake", "cornell", *BAKE_FAST, "-o", str(baked), "--exr", str(exr), "--quiet"]) == 0
    assert main(["optimize", str(baked), "-o", str(out), "-q"]) == 0
    out_files = tuple(json.loads((out / MARK).read_text())["files"])
    assert set(OUT_FILES) <= set(out_files)
    assert sorted(p.name for p in out.iterdir()) == sorted([*out_files, MARK])
    with np.load(baked) as f:
        arrays = {k: f[k] for k in f.files}
    return Cornell(baked, exr, out, arrays, out_files)


@pytest.fixture
def work(tmp_path, monkeypatch) -> Path:
    """A fresh folder that is also the working folder."""
    monkeypatch.chdir(tmp_path)
    return tmp_path
