"""jaxlm.rendering and `jaxlm render`, on a hand-built baked box (tests/synthetic_baked.py)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from PIL import Image

import jaxlm.rendering as R
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.dds import BC7_UNORM
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.optimized import Optimized
from synthetic_baked import quantized_groups, synthetic_baked, write_optimized

CORNELL = R.BUILTIN_CAMERAS["cornell"]
SIZE = (96, 80)


@pytest.fixture(scope="module")
def arrays() -> dict:
    """The box as baked.npz members."""
    return synthetic_baked()


@pytest.fixture(scope="module")
def baked(arrays) -> Baked:
    return Baked.from_arrays(arrays)


@pytest.fixture(scope="module")
def optimized(arrays, tmp_path_factory):
    """(OUT folder, its Optimized, group, decoded lighting): groups of texels equal after
    rounding hq b0 to 0.05."""
    out = tmp_path_factory.mktemp("out")
    group = quantized_groups(arrays["texels"], 0.05)
    decoded = write_optimized(out, arrays, group)
    return out, Optimized.load(out), group, decoded


# ----------------------------------------------------------------------------- shading maths
def test_rnm_weights_are_one_third_for_the_flat_normal(baked):
    weights = R.rnm_weights(baked.normal, baked.basis)
    np.testing.assert_allclose(weights, 1 / 3, atol=1e-6)
    b = R.basis_irradiance(baked.texels, "hq")
    np.testing.assert_allclose(R.rnm_lighting(b, weights), b.mean(axis=1), rtol=1e-5, atol=1e-7)


def test_rnm_weights_follow_the_normal_toward_a_basis_vector(baked):
    # n = b0: n·b1 = n·b2 = -1/3 are clamped to 0, so b0 takes all the weight (Valve's formula).
    weights = R.rnm_weights(baked.basis[:, 0], baked.basis)
    np.testing.assert_allclose(weights, np.tile([1.0, 0.0, 0.0], (len(weights), 1)), atol=1e-6)
    # Tilted halfway from the normal toward b1: b1 weighs most, the weights still sum to 1.
    tilted = baked.normal + baked.basis[:, 1]
    weights = R.rnm_weights(tilted / np.linalg.norm(tilted, axis=1, keepdims=True), baked.basis)
    assert (weights.argmax(axis=1) == 1).all()
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)


def test_tonemap_is_monotonic_and_maps_zero_to_black():
    values = np.linspace(0, 100, 1000)[:, None].repeat(3, axis=1)
    mapped = R.tonemap(values, exposure=1.0)[:, 0].astype(int)
    assert mapped[0] == 0 and mapped[-1] >= 250 and (np.diff(mapped) >= 0).all()


# ----------------------------------------------------------------------------- cameras
def test_primary_rays_centre_and_smaller_axis_fov():
    camera = R.Camera(eye=(1.0, 2.0, 3.0), target=(1.0, 2.0, 0.0), fov_deg=40.0)
    origins, dirs = R.primary_rays(camera, (5, 3))
    np.testing.assert_allclose(origins, np.tile([1, 2, 3], (15, 1)))
    np.testing.assert_allclose(dirs[7], [0, 0, -1], atol=1e-7)          # centre pixel
    # H = 3 is the smaller axis: rows 0 and 2 sit at ±2/3 of the half-height of the fov.
    expected = 2 * np.degrees(np.arctan(2 / 3 * np.tan(np.radians(20.0))))
    angle = np.degrees(np.arccos(np.clip(dirs[2] @ dirs[12], -1, 1)))
    assert angle == pytest.approx(expected, abs=1e-4)
    assert dirs[0, 0] < 0 and dirs[0, 1] > 0                              # top-left pixel: left, up


@pytest.mark.mitsuba
def test_cornell_camera_matches_mitsuba_sensor():
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    sensor_dict = mi.cornell_box()["sensor"]
    width, height = 8, 6
    sensor_dict["film"].update(width=width, height=height)
    sensor = mi.load_dict(sensor_dict)
    _, dirs = R.primary_rays(CORNELL, (width, height))
    for j in range(height):
        for i in range(width):
            ray, _ = sensor.sample_ray(0.0, 0.0, mi.Point2f((i + 0.5) / width, (j + 0.5) / height),
                                       mi.Point2f(0.5, 0.5))
            np.testing.assert_allclose(np.array(ray.d), dirs[j * width + i], atol=1e-6)


def test_default_camera_is_builtin_for_cornell_and_automatic_otherwise(baked):
    assert R.default_camera(dataclasses.replace(baked, scene_name="cornell")) == CORNELL
    # Only scene_name counts: a scene file (""), or an older bake without it (None), is framed.
    assert baked.scene_name is None
    assert R.default_camera(dataclasses.replace(baked, scene_name="")) == R.default_camera(baked)
    vertices = baked.mesh_vertices.astype(np.float64)
    for size in ((64, 64), (128, 48), (40, 100)):
        camera = R.default_camera(baked, size)
        eye, target = np.array(camera.eye), np.array(camera.target)
        np.testing.assert_allclose(target, (vertices.min(0) + vertices.max(0)) / 2, atol=0.05)
        assert eye[1] > target[1] and (np.abs(eye) > np.abs(vertices).max(0)).all()  # above, outside
        # Every vertex projects inside the image, and the scene fills it (> 80% of one side).
        forward = (target - eye) / np.linalg.norm(target - eye)
        right = np.cross(forward, [0, 1, 0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        rel = vertices - eye
        depth = rel @ forward
        half_y = np.tan(np.radians(camera.fov_deg) / 2) / min(1, size[0] / size[1])
        x = rel @ right / depth / (half_y * size[0] / size[1])
        y = rel @ up / depth / half_y
        assert np.abs(x).max() <= 1.0 and np.abs(y).max() <= 1.0
        assert max(np.abs(x).max(), np.abs(y).max()) > 0.8


@pytest.mark.parametrize("text", ["", "1,2,3", "1,2,3,4,5,6,7,8", "a,b,c,d,e,f",
                                  "0,0,0,0,0,0", "0,0,1,0,0,0,190", "0,0,1,0,0,0,nan"])
def test_parse_camera_rejects_bad_input(text):
    with pytest.raises(JaxlmError, match="--camera"):
        R.parse_camera(text)


def test_parse_camera():
    assert R.parse_camera("0,1,2,3,4,5,30") == R.Camera((0, 1, 2), (3, 4, 5), fov_deg=30.0)


# ----------------------------------------------------------------------------- tracing
def traced_hits(baked: Baked, size: tuple[int, int]):
    """The view from CORNELL, and for every pixel whether its ray hit the mesh (bool (H*W,))
    and the hit points float64 (hits, 3), traced on their own."""
    view = R.trace_view(baked, CORNELL, size)
    origins, dirs = R.primary_rays(CORNELL, size)
    prim, bary = R.trace_primary(baked.mesh_vertices, baked.mesh_faces, origins, dirs)
    hit = prim >= 0
    np.testing.assert_array_equal(hit, view.hit.reshape(-1))
    corners = baked.mesh_vertices[baked.mesh_faces[prim[hit]]].astype(np.float64)
    u, v = bary[hit, :1], bary[hit, 1:]
    return view, hit, (1 - u - v) * corners[:, 0] + u * corners[:, 1] + v * corners[:, 2]


def test_each_pixel_reads_the_texel_under_its_hit_point(baked):
    view, hit, points = traced_hits(baked, SIZE)
    assert hit.mean() > 0.7          # the box fills most of the (wider than tall) view
    texel_pos = baked.position[view.texel.reshape(-1)[hit]]
    half_diagonal = np.sqrt(2) / 2 * 2 / 24   # 24 texels over a 2-unit wall
    assert np.linalg.norm(points - texel_pos, axis=1).max() <= half_diagonal + 1e-4


def test_render_shows_background_on_misses_and_is_deterministic(baked):
    far = R.Camera(eye=(0.0, 0.0, 30.0), target=(0.0, 0.0, 0.0), fov_deg=30.0)
    image = R.render(baked, camera=far, size=SIZE)
    assert image.shape == (SIZE[1], SIZE[0], 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(image[0, 0], R.BACKGROUND)
    assert (image[SIZE[1] // 2, SIZE[0] // 2] != R.BACKGROUND).any()
    np.testing.assert_array_equal(image, R.render(baked, camera=far, size=SIZE))


def test_cornell_view_shows_red_left_and_green_right_walls(baked):
    image = R.render(baked, camera=CORNELL, size=(64, 64)).astype(int)
    left, right = image[32, 3], image[32, -4]
    assert left[0] > left[1] + 40 and right[1] > right[0] + 40


def test_lq_differs_from_hq(baked):
    hq = R.render(baked, camera=CORNELL, size=SIZE, config="hq")
    lq = R.render(baked, camera=CORNELL, size=SIZE, config="lq")
    assert (hq != lq).any()
    with pytest.raises(JaxlmError, match="config"):
        R.render(baked, camera=CORNELL, size=SIZE, config="mq")


# ----------------------------------------------------------------------------- optimized sources
def test_optimized_texels_read_the_decoded_dds_through_remap(optimized):
    _, data, group, decoded = optimized
    rows = np.arange(len(group))
    values = R.optimized_texels(data, "lq", rows)
    for k in range(3):
        np.testing.assert_array_equal(values[:, k], decoded[f"lq_b{k}"])


def test_unmerged_optimized_output_renders_like_the_original(arrays, baked, tmp_path):
    write_optimized(tmp_path, arrays, np.arange(len(baked), dtype=np.int32))
    renders = R.render_all(baked, optimized=Optimized.load(tmp_path), camera=CORNELL, size=SIZE)
    # Only the 10-bit BC6H endpoint quantization separates them: at most a level or two.
    assert np.abs(renders.optimized.astype(int) - renders.original).max() <= 2
    assert renders.changed_fraction == 0.0
    np.testing.assert_array_equal(renders.diff, renders.original)


def test_diff_marks_exactly_the_merged_texels_in_red(baked, optimized):
    _, data, group, _ = optimized
    renders = R.render_all(baked, optimized=data, camera=CORNELL, size=SIZE)
    view = R.trace_view(baked, CORNELL, SIZE)
    merged = np.bincount(group)[group] > 1
    expected = np.zeros(view.texel.shape, bool)
    expected[view.hit] = merged[view.texel[view.hit]]
    assert 0 < expected.mean() < 1
    assert renders.changed_fraction == pytest.approx(expected[view.hit].mean())
    red = renders.diff.astype(int) - renders.original
    assert (red[expected][:, 0] >= 0).all() and (renders.diff[expected][:, 0] >= 127).all()
    np.testing.assert_array_equal(renders.diff[~expected], renders.original[~expected])
    assert (renders.optimized != renders.original).any()


def test_diff_error_mode_uses_the_tolerance(baked, optimized):
    _, data, _, _ = optimized
    loose = R.render_all(baked, optimized=data, camera=CORNELL, size=SIZE,
                         diff_mode="error", diff_tol=1e9)
    strict = R.render_all(baked, optimized=data, camera=CORNELL, size=SIZE,
                          diff_mode="error", diff_tol=0.0)
    assert loose.changed_fraction == 0.0 and strict.changed_fraction > 0.9


def test_render_picks_the_requested_view(baked, optimized):
    _, data, _, _ = optimized
    renders = R.render_all(baked, optimized=data, camera=CORNELL, size=SIZE)
    np.testing.assert_array_equal(R.render(baked, optimized=data, camera=CORNELL, size=SIZE),
                                  renders.optimized)
    np.testing.assert_array_equal(R.render(baked, optimized=data, camera=CORNELL, size=SIZE,
                                           diff=True), renders.diff)


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("change, message", [
    (lambda b: b.pop("mesh_uv"), "lacks 'mesh_uv'"),
    (lambda b: b.pop("basis"), "lacks 'basis'"),
    (lambda b: b.update(mesh_faces=b["mesh_faces"] + 1000), "out of range"),
    (lambda b: b.update(mesh_faces=np.zeros((0, 3), np.int32), mesh_albedo=np.zeros((0, 3), np.float32)),
     "no faces"),
    (lambda b: b.update(mesh_uv=b["mesh_uv"][:-1]), "mesh_uv"),
    (lambda b: b["mesh_vertices"].__setitem__((0, 0), np.nan), "NaN"),
    (lambda b: b.update(basis=b["basis"][:, :2]), "basis"),
])
def test_bad_baked_mesh_is_one_clear_error(arrays, change, message):
    """Baked.from_arrays rejects a malformed mesh; render, a Baked it cannot draw."""
    broken = {k: np.array(v, copy=True) for k, v in arrays.items()}
    change(broken)
    with pytest.raises(JaxlmError, match=message):
        R.render(Baked.from_arrays(broken), camera=CORNELL, size=SIZE)


def test_a_baked_without_its_mesh_cannot_render(baked):
    with pytest.raises(JaxlmError, match="lacks 'mesh_vertices', needed to render"):
        R.render(dataclasses.replace(baked, mesh_vertices=None), size=SIZE)


def test_bad_optimized_output_is_one_clear_error(arrays, baked, optimized, tmp_path):
    with pytest.raises(JaxlmError, match="needs an optimized"):
        R.render(baked, diff=True, camera=CORNELL, size=SIZE)
    small = {k: (v[:10] if k in ("texels", "texel_xy") else v) for k, v in arrays.items()}
    write_optimized(tmp_path, small, np.arange(10, dtype=np.int32))
    with pytest.raises(JaxlmError, match="'group' has 10 rows"):
        R.render(baked, optimized=Optimized.load(tmp_path), camera=CORNELL, size=SIZE)
    _, data, _, _ = optimized
    as_bc7 = dataclasses.replace(data.textures["hq_b1"], dxgi_format=BC7_UNORM)
    not_bc6h = dataclasses.replace(data, textures={**data.textures, "hq_b1": as_bc7})
    with pytest.raises(JaxlmError, match="hq_b1 is DXGI format 98, expected a BC6H"):
        R.render(baked, optimized=not_bc6h, camera=CORNELL, size=SIZE)


# ----------------------------------------------------------------------------- CLI
def test_cli_writes_png_and_fails_cleanly(baked, optimized, tmp_path, monkeypatch):
    from jaxlm import cli
    from jaxlm.cli import main

    monkeypatch.setattr(cli, "SUBCOMMANDS", ("render",))  # independent of the other commands

    path = tmp_path / "baked.npz"
    baked.save(path)
    png = tmp_path / "view.png"
    out, data, _, _ = optimized
    assert main(["render", str(path), "--optimized", str(out), "--diff", "--size", "64x48",
                 "--camera", "0,0,3.9,0,0,0,39.3077", "-o", str(png)]) == 0
    image = np.asarray(Image.open(png))
    expected = R.render(baked, optimized=data, diff=True, camera=CORNELL, size=(64, 48))
    np.testing.assert_array_equal(image, expected)

    bad = tmp_path / "bad.png"
    broken = tmp_path / "broken"
    broken.mkdir()
    for f in out.iterdir():
        (broken / f.name).write_bytes(f.read_bytes())
    (broken / "hq_b1.dds").write_bytes(b"DDS garbage")
    for argv in (["--diff"], ["--camera", "1,2"], ["--size", "0x5"],
                 ["--config", "hq", "--optimized", str(tmp_path / "none")],
                 ["--optimized", str(broken)]):
        assert main(["render", str(path), "-o", str(bad), *argv]) == 2
        assert not bad.exists()
    assert main(["render", str(tmp_path / "missing.npz"), "-o", str(bad)]) == 2
    assert not bad.exists()


@pytest.mark.slow
def test_real_cornell_bake_renders_with_mitsubas_camera_and_the_right_texels():
    """The baker's mesh_uv/texel_xy contract, read through render's UV → texel lookup: every
    pixel reads a texel within about a texel of its hit point, from Mitsuba's camera."""
    from jaxlm.studies.bakes import bake_cornell

    baked = bake_cornell(64)
    assert baked.scene_name == "cornell" and R.default_camera(baked) == CORNELL
    size = (64, 64)
    view, hit, points = traced_hits(baked, size)
    assert hit.mean() > 0.85
    tri = baked.mesh_vertices[baked.mesh_faces].astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    texel = np.sqrt(area / len(baked))
    distance = np.linalg.norm(points - baked.position[view.texel.reshape(-1)[hit]], axis=1) / texel
    assert np.median(distance) < 0.6 and np.percentile(distance, 99) < 1.5
    # Mitsuba's layout seen from its camera: the left of the image is world -x.
    column = np.tile(np.arange(size[0]), size[1])[hit]
    assert (points[column < 20, 0] < 0).all() and (points[column > 44, 0] > 0).all()
    image = R.render(baked, size=size)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 100   # lit, not flat


def test_lamp_faces_show_as_emitters_in_the_configs_they_light(arrays, baked):
    lamp = Baked.from_arrays({
        **arrays, "mesh_light": np.array([0 if f in (2, 3) else -1 for f in range(10)], np.int32),
        "scene_json": np.array(json.dumps({"lights": [
            {"type": "rect", "radiance": [1.0, 2.0, 3.0], "configs": ["hq"]}]}))})
    view = R.trace_view(lamp, CORNELL, SIZE)
    on_lamp = np.isin(view.face[view.hit], (2, 3))      # faces 2, 3: the ceiling quad
    assert on_lamp.any() and not on_lamp.all()
    hq = R.view_lighting(view, lamp, lamp.texels, "hq")
    plain = R.view_lighting(view, baked, baked.texels, "hq")
    np.testing.assert_allclose(hq[on_lamp], np.tile(np.pi * np.array([1, 2, 3]), (on_lamp.sum(), 1)), rtol=1e-6)
    np.testing.assert_array_equal(hq[~on_lamp], plain[~on_lamp])
    np.testing.assert_array_equal(R.view_lighting(view, lamp, lamp.texels, "lq"),
                                  R.view_lighting(view, baked, baked.texels, "lq"))


# ----------------------------------------------------------------------------- the runtime sampler
def _shader_bilinear(image: np.ndarray, indirection: np.ndarray, u: float, v: float) -> np.ndarray:
    """lightmap.glsl's jaxlmSample for one UV, a line per statement, scalar float32: image
    (H', W', C) the packed maps, indirection (H, W, 2) uint16."""
    h, w = indirection.shape[:2]
    px, py = np.float32(u) * np.float32(w) - np.float32(0.5), np.float32(v) * np.float32(h) - np.float32(0.5)
    bx, by = np.floor(px), np.floor(py)
    fx, fy = px - bx, py - by
    total = np.zeros(image.shape[2], np.float32)
    for dy, dx, weight in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        x = min(max(int(bx) + dx, 0), w - 1)
        y = min(max(int(by) + dy, 0), h - 1)
        packed = indirection[y, x]
        total += np.float32(weight) * image[packed[1], packed[0]]
    return total


def test_reference_sampler_agrees_with_the_shader_tap_by_tap():
    """A synthetic tiny atlas: 5x3 original pixels, a shuffled 8x4 packed image."""
    rng = np.random.default_rng(1)
    image = rng.random((4, 8, 3)).astype(np.float32)
    indirection = np.stack([rng.integers(0, 8, (3, 5)), rng.integers(0, 4, (3, 5))], axis=-1).astype(np.uint16)
    uv = np.concatenate([rng.random((200, 2)), [[0, 0], [1, 1], [0.5 / 5, 0.5 / 3], [1, 0]]]).astype(np.float32)
    lookup = lambda x, y: image[indirection[y, x, 1], indirection[y, x, 0]][..., None, :]
    got = R.sampling.sample(lookup, uv, (5, 3), (5, 3), "bilinear")[:, 0]
    want = np.array([_shader_bilinear(image, indirection, u, v) for u, v in uv])
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    # At a pixel centre, the four weights put all of it on that pixel.
    centre = R.sampling.sample(lookup, np.array([[2.5 / 5, 1.5 / 3]], np.float32), (5, 3), (5, 3))[0, 0]
    np.testing.assert_allclose(centre, image[indirection[1, 2, 1], indirection[1, 2, 0]], rtol=1e-6)
    nearest = R.sampling.sample(lookup, uv, (5, 3), (5, 3), "nearest")[:, 0]
    x, y = np.minimum((uv * [5, 3]).astype(int), [4, 2]).T
    np.testing.assert_array_equal(nearest, image[indirection[y, x, 1], indirection[y, x, 0]])
    with pytest.raises(JaxlmError, match="filter 'cubic'"):
        R.filter_taps(uv, (5, 3), (5, 3), "cubic")


def test_bilinear_of_the_optimized_output_reads_each_texel_at_its_centre(arrays, baked, optimized):
    _, data, _, decoded = optimized
    # float32 UVs put a centre within ~1e-5 of a texel of it: a neighbour weighs at most that.
    uv = ((baked.texel_xy + 0.5) / baked.atlas_size).astype(np.float32)
    values = R.sample_optimized(data, baked, uv, "hq", ("b0", "b1", "b2"))
    for k in range(3):
        np.testing.assert_allclose(values[:, k], decoded[f"hq_b{k}"], rtol=1e-4, atol=1e-5)
    original = R.sample_baked(baked, uv, "hq", ("b0",))[:, 0]
    np.testing.assert_allclose(original, baked.texels[:, 6:9], rtol=1e-4, atol=1e-5)


@pytest.fixture(scope="module")
def identity_output(baked):
    from jaxlm.pipeline import optimize

    return optimize(baked, layout="identity", progress=False)


def test_bilinear_of_the_identity_output_is_hardware_bilinear_of_its_maps(baked, identity_output):
    """The identity layout through a trivial indirection, sampled by hand, equals hardware
    bilinear (clamp to edge) of its decoded maps (the box atlas is a multiple of 4 wide)
    wherever the four taps are texels: a padding pixel of the identity maps holds its own
    BC encoding of the nearest texel, the indirection that texel's decoded value."""
    from jaxlm.contracts.optimized import build_indirection

    assert identity_output.indirection is None
    assert tuple(identity_output.atlas_size) == tuple(baked.atlas_size)
    through = dataclasses.replace(identity_output, report={"layout": "sorted"},
                                  indirection=build_indirection(baked.texel_xy, baked.texel_xy, baked.atlas_size))
    uv = np.random.default_rng(2).random((3000, 2)).astype(np.float32)
    covered = np.zeros(tuple(baked.atlas_size[::-1]), bool)
    covered[baked.texel_xy[:, 1], baked.texel_xy[:, 0]] = True
    x, y, _ = R.filter_taps(uv, baked.atlas_size, baked.atlas_size)
    uv = uv[covered[y, x].all(axis=1)]
    assert len(uv) > 1500
    hardware = R.sample_optimized(identity_output, baked, uv, "lq", ("b0", "b2", "dom"))
    np.testing.assert_array_equal(R.sample_optimized(through, baked, uv, "lq", ("b0", "b2", "dom")), hardware)
    # Hardware bilinear written out: the four texels of the decoded map (each pixel its own
    # packed pixel), clamped to its edge.
    image = identity_output.decode("lq_b2")
    itself = np.stack(np.meshgrid(np.arange(image.shape[1]), np.arange(image.shape[0])), axis=-1).astype(np.uint16)
    want = np.array([_shader_bilinear(image, itself, u, v) for u, v in uv[:200]])
    np.testing.assert_allclose(hardware[:200, 1], want, rtol=1e-6, atol=1e-7)


def test_render_filters(baked, optimized):
    _, data, _, _ = optimized
    bilinear = R.render(baked, optimized=data, camera=CORNELL, size=SIZE)
    nearest = R.render(baked, optimized=data, camera=CORNELL, size=SIZE, filter="nearest")
    assert (bilinear != nearest).any()
    np.testing.assert_array_equal(bilinear, R.render(baked, optimized=data, camera=CORNELL, size=SIZE,
                                                     filter="bilinear"))
    with pytest.raises(JaxlmError, match="filter"):
        R.render(baked, camera=CORNELL, size=SIZE, filter="trilinear")


def test_an_output_without_its_indirection_or_of_another_atlas_is_one_clear_error(arrays, baked, optimized, tmp_path):
    out, data, _, _ = optimized
    broken = tmp_path / "broken"
    broken.mkdir()
    for f in out.iterdir():
        if f.name != "indirection.dds":
            (broken / f.name).write_bytes(f.read_bytes())
    with pytest.raises(JaxlmError, match="indirection.dds: unreadable"):
        Optimized.load(broken)
    wrong = dataclasses.replace(data, indirection=data.indirection[:-4])
    with pytest.raises(JaxlmError, match="indirection.dds is 84x52, the baked atlas .* is 84x56"):
        R.render(baked, optimized=wrong, camera=CORNELL, size=SIZE)


@pytest.mark.parametrize("language", ["glsl", "hlsl"])
def test_shipped_shaders_use_the_bakers_basis_and_compile(language, tmp_path):
    """The RNM basis in the runtime code is jaxlm.baker.frames'; with glslangValidator
    installed, each compiles in a fragment shader that calls every function."""
    import re
    import shutil
    import subprocess

    from jaxlm.baker.frames import RNM_TANGENT_SPACE
    from jaxlm.rendering.sampling import runtime_shader

    source = runtime_shader(language)
    block = source[source.index("JAXLM_RNM_BASIS[3]"):source.index(";", source.index("JAXLM_RNM_BASIS[3]"))]
    numbers = [float(v) for v in re.findall(r"-?\d+\.\d+", block)]
    np.testing.assert_allclose(np.reshape(numbers, (3, 3)), RNM_TANGENT_SPACE, atol=1e-8)
    validator = shutil.which("glslangValidator")
    if validator is None:
        pytest.skip("glslangValidator is not installed (apt-get install glslang-tools)")
    if language == "glsl":
        main = ("#version 400\n" + source + "\nuniform usampler2D ind; uniform sampler2D m0, m1, m2, m3, m4;\n"
                "in vec2 uv; out vec4 color;\nvoid main() {\n"
                "  JaxlmLightmap a = jaxlmSampleIndirect(uv, ind, m0, m1, m2, m3, m4, 2.0, -1.0);\n"
                "  JaxlmLightmap b = jaxlmSampleIdentity(uv, vec2(1.0), m0, m1, m2, m3, m4, 2.0, -1.0);\n"
                "  JaxlmLightmap c = jaxlmSampleBlocks(uv, ivec2(84, 56), ind, m0, m1, m2, m3, m4, 2.0, -1.0);\n"
                "  color = vec4(jaxlmShade(a, vec3(0, 0, 1)) + jaxlmShade(b, vec3(0, 0, 1))"
                " + jaxlmShade(c, vec3(0, 0, 1)), 1.0);\n}\n")
        path, args = tmp_path / "t.frag", []             # validated as OpenGL GLSL
    else:
        main = (source + "\nTexture2D<uint2> Ind; Texture2D<float3> M0, M1, M2, M3, M4; SamplerState S;\n"
                "float4 main(float2 uv : TEXCOORD0) : SV_Target {\n"
                "  JaxlmLightmap a = jaxlmSampleIndirect(uv, Ind, M0, M1, M2, M3, M4, 2.0, -1.0);\n"
                "  JaxlmLightmap b = jaxlmSampleIdentity(uv, float2(1, 1), S, M0, M1, M2, M3, M4, 2.0, -1.0);\n"
                "  JaxlmLightmap c = jaxlmSampleBlocks(uv, int2(84, 56), Ind, M0, M1, M2, M3, M4, 2.0, -1.0);\n"
                "  return float4(jaxlmShade(a, float3(0, 0, 1)) + jaxlmShade(b, float3(0, 0, 1))"
                " + jaxlmShade(c, float3(0, 0, 1)), 1);\n}\n")
        path, args = tmp_path / "t.hlsl", ["-D", "-S", "frag", "-e", "main", "-V", "-o", str(tmp_path / "t.spv")]
    path.write_text(main)
    result = subprocess.run([validator, *args, str(path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def _shader_blocks(image: np.ndarray, block_indirection: np.ndarray, size, u: float, v: float) -> np.ndarray:
    """lightmap.glsl's jaxlmSampleBlocks for one UV, a line per statement, scalar float32:
    image (H', W', C) the packed maps, block_indirection (ceil(H/4), ceil(W/4), 2) uint16,
    size (W, H) the original atlas."""
    w, h = size
    px, py = np.float32(u) * np.float32(w) - np.float32(0.5), np.float32(v) * np.float32(h) - np.float32(0.5)
    bx, by = np.floor(px), np.floor(py)
    fx, fy = px - bx, py - by
    total = np.zeros(image.shape[2], np.float32)
    for dy, dx, weight in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        x = min(max(int(bx) + dx, 0), w - 1)
        y = min(max(int(by) + dy, 0), h - 1)
        entry = block_indirection[y >> 2, x >> 2].astype(int)
        total += np.float32(weight) * image[entry[1] * 4 + (y & 3), entry[0] * 4 + (x & 3)]
    return total


def test_blocks_reference_sampler_agrees_with_the_shader_tap_by_tap():
    """A synthetic 10x7 original atlas (3x2 blocks, the last ones partial) over a 12x8 packed
    image of 3x2 blocks, shuffled: sample() through packed_pixels equals the transcription."""
    from jaxlm.contracts.optimized import BLOCKS, packed_pixels

    rng = np.random.default_rng(4)
    image = rng.random((8, 12, 3)).astype(np.float32)
    block_ind = np.stack([rng.integers(0, 3, (2, 3)), rng.integers(0, 2, (2, 3))], axis=-1).astype(np.uint16)
    uv = np.concatenate([rng.random((300, 2)), [[0, 0], [1, 1], [0.5 / 10, 0.5 / 7], [1, 0]]]).astype(np.float32)

    def lookup(x, y):
        px, py = packed_pixels(block_ind, BLOCKS, x, y)
        return image[py, px][..., None, :]
    got = R.sampling.sample(lookup, uv, (10, 7), (10, 7), "bilinear")[:, 0]
    want = np.array([_shader_blocks(image, block_ind, (10, 7), u, v) for u, v in uv])
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


@pytest.fixture(scope="module")
def blocks_output(baked):
    from jaxlm.pipeline import optimize

    return optimize(baked, layout="blocks", progress=False, fallback=False)


def test_the_blocks_output_samples_as_its_shader_and_reads_each_texel_at_its_centre(baked, blocks_output):
    """The real blocks output of the box: the reference equals jaxlmSampleBlocks transcribed
    at random UVs, and at texel centres gives the decoded map at remap_xy."""
    out = blocks_output
    w, h = (int(s) for s in baked.atlas_size)
    assert out.indirection.shape == (-(-h // 4), -(-w // 4), 2)
    uv = np.random.default_rng(5).random((300, 2)).astype(np.float32)
    got = R.sample_optimized(out, baked, uv, "hq", ("b1",))[:, 0]
    image = out.decode("hq_b1")
    want = np.array([_shader_blocks(image, out.indirection, (w, h), u, v) for u, v in uv])
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    centres = ((baked.texel_xy + 0.5) / baked.atlas_size).astype(np.float32)
    values = R.sample_optimized(out, baked, centres, "lq", ("dom",))[:, 0]
    np.testing.assert_allclose(values, image_at(out.decode("lq_dom"), out.remap_xy), rtol=1e-4, atol=1e-5)


def image_at(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """image (H, W, C) at pixels xy int (P, 2): (P, C)."""
    return image[xy[:, 1], xy[:, 0]]
