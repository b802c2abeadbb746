"""The recordings as a browser shows them: served with `rerun --serve-web`, opened in headless
Chromium (render_tools.py), checked by their pixels.

Slow (the software renderer takes one to three minutes to load a recording on 2 cores, and
each check watches for over three) and
needs Chromium and Playwright (`apt install chromium`, `pip install 'orepass[browser]'`):
`python -m pytest -m slow tests/test_render.py`. Skipped where either is missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import orepass_app as op
import render_tools as rt
from study_tools import study_with_measurements

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(rt.available() is not None, reason=str(rt.available()))]


# While a recording streams in, the viewer follows its newest frame; once it has it all, it
# shows where the recording opens (before this fix: the last frame, the pass empty). The
# software renderer takes about a minute for the tiny recording on 2 cores, so the checks
# read the screenshots from LOADED_S on.
LOADED_S, WATCH_S = 120.0, 200.0


def _pass_fills_the_view(img: np.ndarray) -> str | None:
    """None if grains fill the 2D view's pass and rest on its gate (the view fitted to the
    pass, the right way up: an upside-down view, or one fitted to the feed box, puts them in
    a strip at its top) and the top plot has lines; else what is wrong."""
    h, w = img.shape[:2]
    view = img[60:h - 60, : w // 2]           # the 2D view, without the bars above and below
    if rt.band_share(view) <= 0.01:
        return "no grains drawn in the 2D view"
    rgb = view[..., :3].astype(int)
    rows = np.flatnonzero((np.abs(rgb - rt.BAND_COLOURS[0]).max(axis=-1) <= 40).any(axis=1))
    if rows.max() <= 0.75 * len(view):
        return "no grains near the bottom of the view"
    if rows.max() - rows.min() <= 0.4 * len(view):
        return "the pass is a strip, not fitted"
    if rt.line_share(img[: h // 2, w // 2:]) <= 1e-3:
        return "the plot is empty"
    return None


def _assert_opens_on_the_flow(shots) -> None:
    loaded = [img for t, img in shots if t >= LOADED_S]
    assert loaded, "the viewer gave no screenshot after loading"
    why = [_pass_fills_the_view(img) for img in loaded]
    assert None in why, f"once loaded: {why}"


def test_a_run_opens_on_the_pass_at_the_gates_opening(tmp_path):
    op.run("test/tiny", seed=1, out_dir=tmp_path)
    _assert_opens_on_the_flow(rt.screenshots(tmp_path / "recording.rrd", tmp_path / "run.png",
                                             timeout_s=WATCH_S, every_s=20))


def test_every_case_of_a_comparison_shows_its_own_pass(tmp_path):
    study, meas = study_with_measurements(tmp_path, name="render", seeds=1)
    text = study.read_text() + '[[cases]]\nname = "narrow"\nscenario = "test/narrow"\n'
    study.write_text(text)
    both = tmp_path / "both.csv"
    op.synth(study, both, seeds=1, workers=2)
    op.compare(study, both, out_dir=tmp_path / "out", workers=2)
    # the second case's tab (the first after "summary" and "tiny"): before, its fill frames
    # inherited the first case's flow time and it opened on the unreleased feed box
    tab = (183, 50)
    _assert_opens_on_the_flow(rt.screenshots(tmp_path / "out" / "compare.rrd",
                                             tmp_path / "narrow.png", click=tab,
                                             timeout_s=WATCH_S + 60, every_s=20))
