"""Driving jaxlm's viewer in headless Debian chromium with Playwright (the browser tests and
the README screenshot). Skips cleanly where chromium or playwright is missing."""

from __future__ import annotations

import base64
import contextlib
import functools
import http.server
import threading
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"
# Headless WebGL2 with EXT_texture_compression_bptc on a machine without a GPU (SwiftShader).
ARGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWS = ("float", "identity", "optimized", "difference")


def missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    if not Path(CHROMIUM).is_file():
        return f"{CHROMIUM} is not installed (scripts/setup.sh installs Debian's chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install -e '.[dev]')"
    return None


def skip_without_browser() -> None:
    reason = missing()
    if reason:
        pytest.skip(reason)


@contextlib.contextmanager
def browser():
    """A headless chromium (playwright Browser); playwright gives it a fresh profile."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        launched = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            yield launched
        finally:
            launched.close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@contextlib.contextmanager
def serve(folder: Path):
    """A static http server of `folder` on localhost in a thread: yields its base URL."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_QuietHandler, directory=str(folder)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}"
    finally:
        server.shutdown()
        server.server_close()


class ViewerPage:
    """One opened viewer page: its console messages and page errors are collected."""

    def __init__(self, browser_, url: str):
        self.page = browser_.new_page()
        self.messages: list[tuple[str, str]] = []
        self.page.on("console", lambda m: self.messages.append((m.type, m.text)))
        self.page.on("pageerror", lambda e: self.messages.append(("pageerror", str(e))))
        self.page.goto(url)
        self.page.wait_for_function("window.jaxlmViewer !== undefined")
        self.page.evaluate("window.jaxlmViewer.then(() => true)")   # raises when the page failed

    def problems(self) -> list[tuple[str, str]]:
        """Console errors, page errors and WebGL warnings seen so far."""
        return [(t, m) for t, m in self.messages if t in ("error", "pageerror") or "WebGL" in m]

    def click(self, element_id: str) -> None:
        self.page.click(f"#{element_id}")

    def pixels(self) -> np.ndarray:
        """The canvas's last frame: uint8 (H, W, 3)."""
        data, width, height = self.page.evaluate(
            "window.jaxlmViewer.then(v => [v.pixels(), v.canvas.width, v.canvas.height])")
        return np.frombuffer(base64.b64decode(data), np.uint8).reshape(height, width, 3)

    def shown(self, view: str, config: str) -> np.ndarray:
        """Click view and config, then the pixels."""
        self.click(f"view-{view}")
        self.click(f"config-{config}")
        return self.pixels()

    def text(self, element_id: str) -> str:
        return self.page.inner_text(f"#{element_id}")


def compare(image: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(mean absolute difference in 8-bit levels over all channels, fraction of pixels with
    a channel off by more than 8 levels)."""
    diff = np.abs(image.astype(np.int16) - reference.astype(np.int16))
    return float(diff.mean()), float((diff.max(axis=2) > 8).mean())
