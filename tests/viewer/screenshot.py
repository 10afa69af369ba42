"""The README's viewer screenshot: bake the Cornell box, optimize it (packed layout, no identity
fallback) and as identity, write the viewer, open it in headless chromium and save the page.

    .venv/bin/python tests/viewer/screenshot.py docs/images/viewer.png [--resolution 64]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from browser import ViewerPage, browser, missing, serve  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", type=Path, help="PNG to write")
    parser.add_argument("--resolution", type=int, default=64, help="Cornell bake resolution (default 64)")
    parser.add_argument("--view", default="optimized", help="view to show (default optimized)")
    args = parser.parse_args()
    if missing():
        sys.exit(f"screenshot: {missing()}")
    from jaxlm.pipeline import optimize
    from jaxlm.studies.bakes import bake_cornell
    from jaxlm.viewer import view

    baked = bake_cornell(args.resolution)
    packed = optimize(baked, layout="optimized", progress=False, fallback=False)
    identity = optimize(baked, layout="identity", progress=False)
    with tempfile.TemporaryDirectory() as folder:
        view(baked, packed, Path(folder) / "v", identity=identity, size=(480, 480))
        with browser() as chromium, serve(Path(folder) / "v") as url:
            page = ViewerPage(chromium, f"{url}/index.html")
            page.page.set_viewport_size({"width": 860, "height": 560})
            page.click(f"view-{args.view}")
            args.output.parent.mkdir(parents=True, exist_ok=True)
            page.page.screenshot(path=str(args.output), full_page=True)
            if page.problems():
                sys.exit(f"screenshot: the page reported {page.problems()}")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
