"""The viewer tests' scenes: real bakes (the Cornell box and tests/viewer/data/yard.json, a
floor, two boxes, a sun for hq, a point light for lq and a sky), each optimized as a packed
layout (no identity fallback, so the indirection path runs) and as the identity layout; the
Cornell box also as the blocks layout."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from jaxlm.contracts.baked import Baked
from jaxlm.contracts.optimized import Optimized

YARD = Path(__file__).parent / "data" / "yard.json"


@dataclass(frozen=True)
class Level:
    """A baked level on disk with its packed ("optimized") and identity OUT folders."""

    baked_path: Path
    packed_dir: Path
    identity_dir: Path

    def load(self) -> tuple[Baked, Optimized, Optimized]:
        return Baked.load(self.baked_path), Optimized.load(self.packed_dir), Optimized.load(self.identity_dir)


def make_level(folder: Path, baked: Baked) -> Level:
    from jaxlm.pipeline import optimize

    level = Level(folder / "baked.npz", folder / "packed", folder / "identity")
    baked.save(level.baked_path)
    packed = optimize(baked, layout="optimized", progress=False, fallback=False)
    assert packed.indirection is not None
    packed.save(level.packed_dir)
    optimize(baked, layout="identity", progress=False).save(level.identity_dir)
    return level


@pytest.fixture(scope="session")
def cornell_level(tmp_path_factory) -> Level:
    from jaxlm.studies.bakes import bake_cornell

    return make_level(tmp_path_factory.mktemp("cornell"), bake_cornell(32))


@pytest.fixture(scope="session")
def yard_level(tmp_path_factory) -> Level:
    from jaxlm.baker.bake import bake

    return make_level(tmp_path_factory.mktemp("yard"), bake(str(YARD)))


@pytest.fixture(scope="session")
def cornell_blocks(cornell_level) -> Optimized:
    """The Cornell level as `--layout blocks` (no identity fallback)."""
    from jaxlm.pipeline import optimize

    blocks = optimize(Baked.load(cornell_level.baked_path), layout="blocks", progress=False, fallback=False)
    assert blocks.indirection is not None
    return blocks
