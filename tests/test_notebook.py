"""docs/notebooks/walkthrough.ipynb executed as a user would (nbclient, a real kernel), on a
tiny one-case study instead of the quick study (its parameters cell replaced), so the
notebook cannot rot: every cell runs, the tables come out as DataFrames and the viewer as a
widget."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("rerun_notebook")
pytest.importorskip("pandas")

NOTEBOOK = Path(__file__).resolve().parent.parent / "docs" / "notebooks" / "walkthrough.ipynb"
TINY_STUDY = '[study]\nname = "nb"\nseeds = 2\n[[cases]]\nname = "tiny"\nscenario = "test/tiny"\n'


def test_walkthrough_notebook_runs_on_a_tiny_study(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(TINY_STUDY)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1
    params[0].source = (f"STUDY = {str(study)!r}\nHIDDEN = 'air_drag:c_d=1.5'\n"
                        f"CANDIDATES = ['air_drag']\nSEEDS = 2\nMAX_EVALS = 3\nWORKERS = 2\n"
                        f"OUT = {str(tmp_path / 'nb')!r}\n")
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors, errors
    mimes = [set(o.get("data", {})) for c in code for o in c.outputs]
    assert any("application/vnd.jupyter.widget-view+json" in m for m in mimes)   # the viewer
    assert sum("text/html" in m for m in mimes) >= 4        # DataFrames render as HTML tables
    text = "".join(o.get("text", "") for c in code for o in c.outputs)
    assert "score" in text and " -> " in text               # the error before and after
    assert (tmp_path / "nb" / "calibrate" / "calibrated.toml").is_file()
