"""Regenerate docs/screenshot_3d.png: the Panda's offline animation in headless chromium.

Usage: ``python tests/browser/make_screenshot.py [output.png]`` (takes a minute or two: the
page parses ~10 MB of COLLADA meshes in software WebGL).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import vsc_browser  # noqa: E402

from vsc.arm import load_arm  # noqa: E402
from vsc.simulation import Results  # noqa: E402
from vsc.viewer import write_animation_html  # noqa: E402


def demo_results(arm) -> Results:
    """Two seconds of smooth motion and stiffness in [20, 180] N m/rad on every joint."""
    n = arm.n
    t = np.linspace(0.0, 2.0, 201)
    phase = np.random.default_rng(0).uniform(0, 2 * np.pi, n)
    q = 0.6 * np.sin(np.pi * t[:, None] + phase)
    k = 100.0 + 80.0 * np.sin(np.pi * t[:, None] + phase + 1.0)
    zeros = np.zeros_like(q)
    return Results(t=t, q=q, dq=zeros, theta=q, dtheta=zeros, k=k, dk=zeros, s=k, ds=zeros,
                   tau=zeros, tau_k=k, u_k=zeros, q_des=q + 0.05, k_des=k,
                   meta={"vsa": {"stiffness_min": [20.0] * n, "stiffness_max": [180.0] * n}})


def main(out: str = "docs/screenshot_3d.png") -> None:
    """Write the screenshot to ``out``."""
    arm = load_arm("panda")
    with tempfile.TemporaryDirectory() as tmp:
        page_path = write_animation_html(demo_results(arm), Path(tmp) / "panda.html", arm)
        with vsc_browser.launch() as browser, vsc_browser.new_page(browser, 1100, 720) as page:
            page.goto(page_path.as_uri(), wait_until="commit", timeout=300000)
            page.wait_for_function("window.vsc && window.vsc.loaded", timeout=300000)
            page.evaluate("viewer.animator.pause(); viewer.animator.seek(0.5)")
            page.wait_for_timeout(1000)
            page.screenshot(path=out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
