"""The bakes the notebooks study, by notebook size ("small" in CI, "full" by hand): the
built-in Cornell box baked now, the monastery bakes from bench_data() (jaxlm.studies.data), and
the camera each is viewed from."""

from __future__ import annotations

from jaxlm.contracts.baked import Baked
from jaxlm.rendering import Camera, default_camera
from jaxlm.studies.data import monastery_bake

CORNELL_RESOLUTION = {"small": 64, "full": 256}
MONASTERY_STUDY_SIZES = {"small": (), "full": (1024, 512)}   # merge_criteria: the first present
# Views for the study: the monastery's courtyard (the automatic camera shows the whole level
# from far above, too small to judge texels by).
STUDY_CAMERAS = {"monastery": Camera(eye=(28.0, 22.0, 34.0), target=(0.0, 4.0, 0.0), fov_deg=55.0)}


def check_size(size: str) -> str:
    """`size` if it is a notebook size ("small" or "full"); ValueError otherwise."""
    if size not in CORNELL_RESOLUTION:
        raise ValueError(f"notebook size {size!r} is not one of {tuple(CORNELL_RESOLUTION)}")
    return size


def study_camera(name: str, baked: Baked, size: tuple[int, int]) -> Camera:
    """The camera of data set `name`: STUDY_CAMERAS, else render's default for the scene."""
    return STUDY_CAMERAS.get(name) or default_camera(baked, size)


def bake_cornell(resolution: int) -> Baked:
    """The built-in Cornell box baked now at `resolution`²."""
    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.scene import builtin_scene, with_settings

    scene = with_settings(builtin_scene("cornell"), resolution=resolution)
    return bake_scene(scene, progress=False, log=None).baked()


def study_bakes(size: str) -> dict[str, Baked]:
    """merge_criteria's data: cornell baked now (64² small, 256² full) and, at full size, the
    first monastery bake of MONASTERY_STUDY_SIZES present in bench_data() (none: left out)."""
    bakes = {"cornell": bake_cornell(CORNELL_RESOLUTION[check_size(size)])}
    for side in MONASTERY_STUDY_SIZES[size]:
        if monastery_bake(side).is_file():
            bakes["monastery"] = Baked.load(monastery_bake(side))
            break
    return bakes
