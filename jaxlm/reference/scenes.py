"""The scene files in and beside the repository that the references and the benchmarks bake
(paths only; a file outside the repository may be absent)."""

from __future__ import annotations

from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[2]   # the checkout this package runs from
SHARED_LEVEL = REPOSITORY.parent / "shared" / "scenes" / "samurai_monastry.obj"   # 125k triangles
MONASTERY_SCENE = REPOSITORY / "benchmarks" / "scenes" / "monastery.json"   # SHARED_LEVEL, lit
YARD_SCENE = REPOSITORY / "tests" / "data" / "mitsuba_yard.json"   # ground, boxes, an OBJ wedge
