"""A recording opened in Rerun's web viewer in headless Chromium, as a user's browser shows it.

The server of `--serve` (`rerun --serve-web FILE.rrd`) serves the file and the viewer;
Playwright drives Debian's Chromium (software WebGL: SwiftShader) and takes screenshots until
the views have drawn or the time is up. The checks read pixels: the grains' colour bands in the 2D view's region, and
coloured plot lines (saturated pixels) in the plots' region; the viewer's own chrome is grey.

    python tests/render_tools.py FILE.rrd OUT.png     # one screenshot, for a person to look at
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

import numpy as np

from orepass_app.recording.viewer_process import free_port, serve_recording_files, stop

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# the machine's closed network refuses Chromium's background connections; SwiftShader draws
# WebGL without a GPU
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--ignore-gpu-blocklist", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic"]
VIEWPORT = dict(width=1600, height=900)
BAND_COLOURS = np.array([[230, 200, 40], [60, 90, 160]])   # run_recording.BAND_COLOURS


def available() -> str | None:
    """Why the browser check cannot run here, or None."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install 'orepass[browser]')"
    if not Path(CHROMIUM).exists():
        return "no chromium (Debian: apt install chromium)"
    return None


def band_share(img: np.ndarray) -> float:
    """Share of the pixels within 40 of a grain band colour."""
    rgb = img[..., :3].astype(int)
    d = np.min([np.abs(rgb - c).max(axis=-1) for c in BAND_COLOURS], axis=0)
    return float((d <= 40).mean())


def line_share(img: np.ndarray) -> float:
    """Share of saturated pixels (plot lines, legend dots); the viewer's chrome is grey."""
    rgb = img[..., :3].astype(int)
    return float(((rgb.max(axis=-1) - rgb.min(axis=-1)) > 80).mean())


def screenshots(rrd: Path, out: Path, *, timeout_s: float = 240.0, every_s: float = 10.0,
                ready=None, click: tuple[int, int] | None = None
                ) -> list[tuple[float, np.ndarray]]:
    """Serve `rrd`, open it, screenshot to `out` every `every_s` until `ready(image)` says
    so (or the time is up); returns every (seconds since the page opened, (H, W, 4) image).
    `click`: a point clicked before each screenshot (a tab: the viewer draws on a canvas,
    no DOM to find)."""
    from PIL import Image
    from playwright.sync_api import sync_playwright

    grpc, web = free_port(), free_port()
    # the product's own `--serve` path (demo, compare, diagnose, calibrate): it returns once
    # the web port answers
    server, url = serve_recording_files([rrd], "127.0.0.1", web, grpc)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=CHROMIUM_ARGS)
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(url)
            start = time.monotonic()
            end = start + timeout_s
            shots = []
            while True:
                time.sleep(every_s)
                if click is not None:
                    page.mouse.click(*click)
                    time.sleep(1.0)
                page.screenshot(path=str(out), timeout=180_000)   # a busy software renderer
                img = np.asarray(Image.open(out))
                shots.append((time.monotonic() - start, img))
                if (ready is not None and ready(img)) or time.monotonic() > end:
                    break
            browser.close()
    finally:
        stop(server)
    return shots


if __name__ == "__main__":
    _, image = screenshots(Path(sys.argv[1]), Path(sys.argv[2]), timeout_s=float(
        sys.argv[3]) if len(sys.argv) > 3 else 60.0)[-1]
    h, w = image.shape[:2]
    print(f"2D view bands {band_share(image[:, : w // 2]):.3f}, "
          f"plots lines {line_share(image[: h // 2, w // 2:]):.3f}")
