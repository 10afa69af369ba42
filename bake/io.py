"""Bake outputs: baked.npz (jaxlm.contracts.baked) and the ten maps as OpenEXR images.

Both are written atomically: to a temporary name beside the target, renamed when complete,
so Ctrl-C or a crash leaves no partial output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS, MAPS, map_columns
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_dir, check_output


EXR_KIND = "exr"   # the OUTPUT_MARK kind of an --exr folder


def check_bake_outputs(path: str | Path, exr_dir: str | Path | None, inputs=(), force: bool = False) -> None:
    """The output policy for a bake (jaxlm.contracts.files.check_output), before it starts:
    baked.npz may not lie inside the EXR folder that replacing would remove."""
    out = check_output(path, inputs=inputs, what="-o")
    if exr_dir is not None:
        folder = check_output(exr_dir, inputs=inputs, kind=EXR_KIND, force=force, what="--exr")
        if folder == out or folder in out.parents:
            raise JaxlmError(f"-o {path}: lies inside the --exr folder {exr_dir}, which is replaced whole; "
                             "write baked.npz elsewhere")


def write_baked(path: str | Path, baked: Baked, exr_dir: str | Path | None = None, force: bool = False) -> None:
    """Write baked.npz (and, with exr_dir, the EXR maps) atomically, after the checks of
    check_bake_outputs."""
    check_bake_outputs(path, exr_dir, force=force)
    if exr_dir is None:
        baked.save(path)
        return
    with atomic_dir(exr_dir, EXR_KIND) as tmp:
        write_exr_maps(tmp, baked)
        baked.save(path)


def write_exr_maps(folder: str | Path, baked: Baked) -> list[Path]:
    """The ten maps as float32 RGB OpenEXR images in atlas layout: `{hq,lq}_{dir,dom,b0,b1,b2}.exr`.

    Image row y, column x is texel (x, y) (texel_xy); empty texels take the value of the
    nearest covered one, so bilinear filtering at chart borders reads no black.
    Returns the paths written.
    """
    import OpenEXR

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    width, height = (int(x) for x in baked.atlas_size)
    fill = fill_index(baked.texel_xy, baked.atlas_size) if len(baked) else None
    written = []
    for config in CONFIGS:
        for name in MAPS:
            if fill is None:
                image = np.zeros((height, width, 3), dtype=np.float32)
            else:
                image = np.ascontiguousarray(baked.texels[:, map_columns(config, name)][fill], dtype=np.float32)
            path = folder / f"{config}_{name}.exr"
            header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
            try:
                with OpenEXR.File(header, {"RGB": image}) as f:
                    f.write(str(path))
            except RuntimeError as e:   # OpenEXR reports a full disk or a size limit this way
                raise JaxlmError(f"--exr: cannot write {path.name} ({e})") from None
            written.append(path)
    return written
