"""The sky's dir (bake/direct.py): π n minus the occluded directions' share (a control variate)."""

import numpy as np

FLOOR = {"shape": "rectangle", "transform": [[5, 0, 0, 0], [0, 5, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}
# a wall standing on the floor's +x edge, facing -x
WALL = {"shape": "rectangle", "transform": [[0, 0, 1, 5], [0, 5, 0, 0], [-5, 0, 0, 5], [0, 0, 0, 1]]}


def sky_bake(meshes, samples):
    from jaxlm.baker.bake import bake_scene
    from jaxlm.baker.scene import scene_from_dict

    d = {"meshes": meshes, "lights": [{"type": "sky", "radiance": [1.0, 1.0, 1.0]}],
         "bake": {"resolution": 64, "bounces": 0, "samples": samples, "seed": 0, "denoise": False}}
    return bake_scene(scene_from_dict(d, "."), progress=False, log=None)


def test_open_floor_gets_exactly_its_normal_at_few_samples():
    result = sky_bake([FLOOR], samples=4)
    np.testing.assert_allclose(result.texels[:, 0:3], result.samples.normal, atol=1e-6)


def test_a_wall_tilts_the_floor_dir_away_from_it():
    result = sky_bake([FLOOR, WALL], samples=64)
    floor = np.abs(result.samples.normal[:, 2] - 1) < 1e-6
    x = result.samples.position[floor, 0]
    dir_x = result.texels[floor, 0]
    near, far = (x > 3.5) & (x < 4.5), x < -3.5
    assert np.all(dir_x[near] < -0.05)                        # the wall hides the +x sky
    assert np.median(dir_x[near]) < np.median(dir_x[far]) < 0
