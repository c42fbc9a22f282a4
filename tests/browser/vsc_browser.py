"""Helpers for the real-browser tests: Debian's chromium driven by playwright (headless).

WebGL runs on SwiftShader (software rendering), so no GPU is needed. No browser is ever
downloaded: the executable is /usr/bin/chromium.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import numpy as np

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--no-first-run",
]

#: JavaScript: counts of three.js objects below a meshcat path (a list of names).
COUNT_JS = """(path) => {
  const node = viewer.scene_tree.find(path);
  const out = {meshes: 0, points: 0, sprites: 0, named_markers: 0};
  node.object.traverse(o => {
    if (o.isMesh) out.meshes++;
    if (o.isPoints) out.points++;
    if (o.isSprite) out.sprites++;
    if (o.name === "vsc_marker") out.named_markers++;
  });
  return out;
}"""


def available() -> bool:
    """Whether chromium and playwright are there."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return False
    return os.path.exists(CHROMIUM)


@contextlib.contextmanager
def launch() -> Iterator[object]:
    """A headless chromium (closed afterwards)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            yield browser
        finally:
            browser.close()


@contextlib.contextmanager
def new_page(browser, width: int = 900, height: int = 600) -> Iterator[object]:
    """A fresh page of `browser` (closed afterwards)."""
    page = browser.new_page(viewport={"width": width, "height": height})
    try:
        yield page
    finally:
        page.close()


def pixel_stats(png: bytes) -> tuple[int, float]:
    """Distinct colours and the fraction of pixels that differ from the most common colour."""
    import io

    import matplotlib.image as mpimg

    img = mpimg.imread(io.BytesIO(png), format="png")[..., :3]
    codes = np.round(img * 255).astype(np.int64)
    flat = codes[..., 0] * 65536 + codes[..., 1] * 256 + codes[..., 2]
    values, counts = np.unique(flat.ravel(), return_counts=True)
    return int(values.size), float(1.0 - counts.max() / flat.size)


def saturated_fraction(png: bytes, threshold: float = 0.3) -> float:
    """Fraction of strongly coloured pixels (max − min channel > threshold).

    The scene's background is a white-to-grey gradient and the grid is grey, so coloured
    pixels come from the arm, the stiffness markers and the legend.
    """
    import io

    import matplotlib.image as mpimg

    img = mpimg.imread(io.BytesIO(png), format="png")[..., :3]
    spread = img.max(axis=-1) - img.min(axis=-1)
    return float(np.mean(spread > threshold))
