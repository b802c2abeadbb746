"""docs/notebooks/walkthrough.ipynb executed as a user would (nbclient, a real kernel), on a
tiny one-case study instead of the quick study (its parameters cell replaced), so the
notebook cannot rot: every cell runs, the tables come out as DataFrames and the viewer as an
IFrame on the web viewer that op.show serves from rerun-sdk, which answers on 127.0.0.1 while
the kernel runs and is gone once the kernel has shut down."""

from __future__ import annotations

import os
import re
import time
import urllib.request
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("pandas")
pytest.importorskip("IPython")

from nbclient.util import run_sync  # noqa: E402

NOTEBOOK = Path(__file__).resolve().parent.parent / "docs" / "notebooks" / "walkthrough.ipynb"
TINY_STUDY = '[study]\nname = "nb"\nseeds = 2\n[[cases]]\nname = "tiny"\nscenario = "test/tiny"\n'


def _processes_naming(text: str) -> list[int]:
    """Pids of the processes whose command line contains `text` (Linux /proc)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in cmd:
            found.append(int(pid))
    return found


def _shut_down(client) -> None:
    """The kernel shut down gracefully (nbclient's default: a shutdown request, so the
    kernel's atexit handlers run), and the client's channels closed."""
    if client.km is None:
        return
    if run_sync(client.km.is_alive)():
        run_sync(client.km.shutdown_kernel)(now=False)
    run_sync(client.km.cleanup_resources)()
    client.kc.stop_channels()


def test_walkthrough_notebook_runs_on_a_tiny_study(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(TINY_STUDY)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1
    params[0].source = (f"STUDY = {str(study)!r}\nHIDDEN = 'air_drag:c_d=1.5'\n"
                        f"CANDIDATES = ['air_drag']\nSEEDS = 2\nMAX_EVALS = 3\nWORKERS = 2\n"
                        f"OUT = {str(tmp_path / 'nb')!r}\n")
    recording = str(tmp_path / "nb" / "run" / "recording.rrd")
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    try:
        client.execute(cleanup_kc=False)            # the kernel, and its viewer, still up
        code = [c for c in nb.cells if c.cell_type == "code"]
        errors = [o for c in code for o in c.outputs if o.output_type == "error"]
        assert not errors, errors
        (viewer,) = [c for c in code if "op.show(" in c.source]
        (shown,) = [o for o in viewer.outputs if "text/html" in o.get("data", {})]
        html = shown["data"]["text/html"]
        src = re.search(r'<iframe[^>]*\ssrc="(http://127\.0\.0\.1:\d+/[^"]*)"', html)
        assert src, html
        assert "?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A" in src.group(1)
        with urllib.request.urlopen(src.group(1).split("?")[0], timeout=10) as reply:
            assert reply.status == 200 and b"<html" in reply.read().lower()
        assert _processes_naming(recording), "no viewer process serving the recording"
        mimes = [set(o.get("data", {})) for c in code if c is not viewer for o in c.outputs]
        assert sum("text/html" in m for m in mimes) >= 4    # DataFrames render as HTML tables
        text = "".join(o.get("text", "") for c in code for o in c.outputs)
        assert "score" in text and " -> " in text           # the error before and after
        assert (tmp_path / "nb" / "calibrate" / "calibrated.toml").is_file()
    finally:
        _shut_down(client)              # as execute() itself would have, at its end
    deadline = time.monotonic() + 10
    while (left := _processes_naming(recording)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not left, f"the served viewer outlived the kernel: pids {left}"
