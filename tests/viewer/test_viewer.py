"""`jaxlm view` in a real browser (headless Debian chromium, SwiftShader WebGL2 with
EXT_texture_compression_bptc): the page draws what `jaxlm render --filter bilinear` draws,
every view draws, the console stays clean; and the folder it writes."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from browser import VIEWS, ViewerPage, browser, compare, serve, skip_without_browser
from jaxlm.cli import main
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.optimized import Optimized
from jaxlm.rendering import BACKGROUND, render_all
from jaxlm.rendering.sampling import runtime_shader
from jaxlm.viewer import view
from synthetic_baked import quantized_groups, synthetic_baked, write_optimized

SIZE = (96, 96)
MEAN_LIMIT, FAR_OFF_LIMIT = 2.0, 0.01   # the goal: mean |d| <= 2/255, <= 1 % pixels off by > 8/255


@pytest.fixture(scope="module")
def chromium():
    skip_without_browser()
    with browser() as launched:
        yield launched


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """The synthetic box (tests/synthetic_baked.py) with a packed OUT of constant BC6H blocks."""
    folder = tmp_path_factory.mktemp("box")
    arrays = synthetic_baked(chart=12, pad=2)
    write_optimized(folder / "out", arrays, quantized_groups(arrays["texels"], 0.05))
    return Baked.from_arrays(arrays), Optimized.load(folder / "out"), folder


def open_viewer(chromium, folder):
    with serve(folder) as url:
        page = ViewerPage(chromium, f"{url}/index.html")
        yield page
        page.page.close()


def check_matches_render(page: ViewerPage, baked, packed, identity, size, configs=("hq", "lq")):
    """Every view of every config against `jaxlm render` of the same data: the issue's limits."""
    results = {}
    for config in configs:
        renders = render_all(baked, optimized=packed, size=size, config=config)
        references = {"float": renders.original, "optimized": renders.optimized}
        if identity is not None:
            references["identity"] = render_all(baked, optimized=identity, size=size, config=config).optimized
        for name, reference in references.items():
            image = page.shown(name, config)
            mean, far_off = compare(image, reference)
            results[name, config] = (mean, far_off)
            assert mean <= MEAN_LIMIT and far_off <= FAR_OFF_LIMIT, (name, config, mean, far_off)
            # Each view shows its own data: where two references differ visibly, it is nearer its own.
            for other, other_reference in references.items():
                if compare(reference, other_reference)[0] > 1.0:
                    assert compare(image, other_reference)[0] > mean, (name, other, config)
    return results


def check_every_view_draws(page: ViewerPage, baked, size, views=VIEWS):
    """Each view of each config draws the scene where `jaxlm render` sees it (not only the
    background) and says its bytes."""
    covered = render_all(baked, size=size).view.hit.mean()
    for config in ("hq", "lq"):
        for name in views:
            image = page.shown(name, config)
            drawn = (image != BACKGROUND).any(axis=2).mean()
            assert drawn >= 0.95 * covered > 0, (name, config, drawn, covered)
            assert name in page.text("readout") and "bytes" in page.text("readout")
    assert page.problems() == []


def test_page_inlines_the_shipped_glsl_and_opens_at_the_render_camera(box, tmp_path):
    baked, packed, _ = box
    result = view(baked, packed, tmp_path / "v", with_identity=False, size=SIZE, validate="never")
    html = (tmp_path / "v" / "index.html").read_text()
    assert runtime_shader("glsl") in html           # the function text itself, not a copy of it
    meta = json.loads(re.search(r'<script type="application/json" id="jaxlm-meta">(.*?)</script>', html, re.S)
                      .group(1).replace("<\\/", "</"))
    assert meta["camera"]["eye"] == list(result.camera.eye) and meta["exposure"] == result.exposure
    assert meta["exposure"]["hq"] == render_all(baked, size=SIZE).exposure
    assert sorted(p.name for p in (tmp_path / "v").iterdir()) == [".jaxlm-output", "data.js", "fallback.bin",
                                                                  "index.html", "level.glb"]
    assert "http" not in html.replace("http(s)", "")   # nothing loads from the network


def test_box_viewer_draws_what_render_draws(chromium, box, tmp_path):
    baked, packed, _ = box
    view(baked, packed, tmp_path / "v", with_identity=False, size=SIZE, validate="never")
    for page in open_viewer(chromium, tmp_path / "v"):
        assert "EXT_texture_compression_bptc" in page.text("readout")
        check_matches_render(page, baked, packed, None, SIZE)
        check_every_view_draws(page, baked, SIZE, ("float", "optimized", "difference"))
        assert page.page.is_disabled("#view-identity")


def test_file_url_works_without_a_server(chromium, box, tmp_path):
    baked, packed, _ = box
    view(baked, packed, tmp_path / "v", with_identity=False, size=SIZE, validate="never")
    page = ViewerPage(chromium, (tmp_path / "v" / "index.html").as_uri())
    assert compare(page.shown("optimized", "hq"), render_all(baked, optimized=packed, size=SIZE).optimized)[0] <= MEAN_LIMIT
    assert page.problems() == []
    page.page.close()


def test_without_bptc_the_page_says_so_and_draws_decoded_halves(chromium, box, tmp_path):
    baked, packed, _ = box
    view(baked, packed, tmp_path / "v", with_identity=False, size=SIZE, validate="never")
    with serve(tmp_path / "v") as url:
        page = chromium.new_page()
        # Hide the extension, as a browser without it would.
        page.add_init_script("""(() => { const get = WebGL2RenderingContext.prototype.getExtension;
            WebGL2RenderingContext.prototype.getExtension = function (name) {
                return name === 'EXT_texture_compression_bptc' ? null : get.call(this, name); }; })()""")
        viewer = ViewerPage.__new__(ViewerPage)
        viewer.page, viewer.messages = page, []
        page.on("console", lambda m: viewer.messages.append((m.type, m.text)))
        page.goto(f"{url}/index.html")
        page.wait_for_function("window.jaxlmViewer !== undefined")
        page.evaluate("window.jaxlmViewer.then(() => true)")
        assert "EXT_texture_compression_bptc is missing" in viewer.text("notice")
        assert "decoded half floats" in viewer.text("readout")
        check_matches_render(viewer, baked, packed, None, SIZE, configs=("hq",))
        assert viewer.problems() == []
        page.close()


@pytest.mark.slow
@pytest.mark.parametrize("level_name", ["cornell_level", "yard_level"])
def test_real_bakes_match_render_in_every_view(chromium, level_name, request, tmp_path):
    """The core check: BC6H blocks on the browser's GPU path through the shipped GLSL, against
    `jaxlm render --filter bilinear` of the same OUT at the same camera."""
    baked, packed, identity = request.getfixturevalue(level_name).load()
    size = (128, 128)
    view(baked, packed, tmp_path / "v", identity=identity, size=size)
    for page in open_viewer(chromium, tmp_path / "v"):
        results = check_matches_render(page, baked, packed, identity, size)
        print(level_name, {f"{v}/{c}": f"mean {m:.3f}/255, {f:.3%} > 8/255" for (v, c), (m, f) in results.items()})
        check_every_view_draws(page, baked, size)
        # The camera moves: orbit (drag) and fly (keys) change the picture; reset restores it.
        home = page.pixels()
        box = page.page.locator("#view").bounding_box()
        page.page.mouse.move(box["x"] + 40, box["y"] + 60)
        page.page.mouse.down()
        page.page.mouse.move(box["x"] + 70, box["y"] + 50)
        page.page.mouse.up()
        assert (page.pixels() != home).any()
        page.click("camera-fly")
        page.page.focus("#view")
        page.page.keyboard.press("w")
        page.click("camera-reset")
        assert (page.pixels() == home).all()
        assert page.problems() == []


def test_cli_writes_the_viewer_folder_and_replaces_only_a_viewer(box, tmp_path, capsys):
    baked, _, folder = box
    baked_path = tmp_path / "baked.npz"
    baked.save(baked_path)
    args = ["view", str(baked_path), str(folder / "out"), "--no-identity", "--size", "64x48", "--validate", "never"]
    assert main([*args, "-o", str(tmp_path / "v")]) == 0
    assert "index.html" in capsys.readouterr().out
    assert 'width="64" height="48"' in (tmp_path / "v" / "index.html").read_text()
    assert main([*args, "-o", str(tmp_path / "v")]) == 0          # an earlier viewer: replaced
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    assert main([*args, "-o", str(tmp_path / "mine")]) == 2       # not a viewer: refused
    assert "not a jaxlm view output" in capsys.readouterr().err
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["notes.txt"]


@pytest.mark.slow
def test_an_identity_out_is_both_the_optimized_and_the_identity_view(chromium, yard_level, tmp_path):
    baked, _, identity = yard_level.load()
    size = (96, 96)
    view(baked, identity, tmp_path / "v", size=size)
    reference = render_all(baked, optimized=identity, size=size).optimized
    for page in open_viewer(chromium, tmp_path / "v"):
        for name in ("identity", "optimized"):
            mean, far_off = compare(page.shown(name, "hq"), reference)
            assert mean <= MEAN_LIMIT and far_off <= FAR_OFF_LIMIT, (name, mean, far_off)
            assert "layout identity, which OUT ships" in page.text("readout")
        check_every_view_draws(page, baked, size)


@pytest.mark.slow
def test_the_blocks_layout_matches_render(chromium, cornell_level, cornell_blocks, tmp_path):
    """OUT of `--layout blocks`: jaxlmSampleBlocks through the per-block indirection."""
    baked, _, identity = cornell_level.load()
    blocks = cornell_blocks
    assert blocks.layout == "blocks"
    size = (96, 96)
    view(baked, blocks, tmp_path / "v", identity=identity, size=size)
    for page in open_viewer(chromium, tmp_path / "v"):
        results = check_matches_render(page, baked, blocks, identity, size)
        print("cornell blocks", {f"{v}/{c}": f"mean {m:.3f}/255, {f:.3%} > 8/255" for (v, c), (m, f) in results.items()})
        page.shown("optimized", "hq")
        assert "layout blocks, which OUT ships" in page.text("readout")
        assert page.problems() == []
