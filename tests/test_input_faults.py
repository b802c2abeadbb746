"""Input that breaks the reader, not a field rule: one line and exit 2, and nothing deleted.

A folder where the file should be (chmod 000 does not stop root), bytes that are not UTF-8,
TOML nested deeper than Python's recursion limit, a Dask address without a port or with the
dashboard's scheme, `synth --out` naming a folder: each is refused before any run starts and
before any earlier output is touched. Through the real command line, in a subprocess.
"""

from __future__ import annotations

import pytest

from test_input_errors import assert_one_line

DEEP = "a = " + "[" * 5000 + "]" * 5000 + "\n"
STUDY = '[study]\nname = "s"\nseeds = 2\n[[cases]]\nname = "coarse"\nscenario = "quick/coarse"\n'


def _bad_file(tmp_path, kind: str, name: str):
    path = tmp_path / name
    if kind == "folder":
        path.mkdir()
    elif kind == "not utf-8":
        path.write_bytes(b'name = "caf\xe9"\n')
    else:
        path.write_text(DEEP)
    return path


KINDS = {"folder": "directory", "not utf-8": "UTF-8", "deep": "nested too deeply"}


@pytest.mark.parametrize("kind", list(KINDS))
def test_an_unreadable_scenario_is_one_line(kind, tmp_path, orepass):
    path = _bad_file(tmp_path, kind, "s.toml")
    proc = orepass("run", path, "--out", tmp_path / "out", "--quiet")
    assert_one_line(proc, str(path), "file", KINDS[kind])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind", list(KINDS))
def test_an_unreadable_study_is_one_line(kind, tmp_path, orepass):
    path = _bad_file(tmp_path, kind, "study.toml")
    proc = orepass("compare", path, "--no-cache")
    assert_one_line(proc, str(path), "file", KINDS[kind])


def test_a_scenario_a_study_names_that_is_deep_toml_is_one_line(tmp_path, orepass):
    (tmp_path / "deep.toml").write_text(DEEP)
    study = tmp_path / "study.toml"
    study.write_text(STUDY.replace('"quick/coarse"', '"deep.toml"'))
    proc = orepass("compare", study, "--no-cache")
    assert_one_line(proc, "deep.toml", "nested too deeply")


@pytest.mark.parametrize("address", ["localhost", "http://x", "tcp://host:port", "tcp://:8786"])
def test_a_malformed_dask_address_is_refused_before_compare_json_goes(address, tmp_path,
                                                                      orepass):
    out = tmp_path / "out"
    out.mkdir()
    (out / "compare.json").write_text('{"earlier": true}')
    proc = orepass("compare", "lopes2019", "--out", out, "--executor", "dask", "--address",
                   address)
    assert_one_line(proc, "--address", address)
    assert (out / "compare.json").read_text() == '{"earlier": true}'


def test_synth_csv_naming_a_folder_is_refused_before_any_run(tmp_path, orepass):
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    folder = tmp_path / "m.csv"
    folder.mkdir()
    proc = orepass("synth", study, "--csv", folder, "--no-cache", "--workers", "1")
    assert_one_line(proc, "--csv", "is a directory")
    assert "runs" not in proc.stderr.split("error:")[0]     # no progress: nothing ran
    assert list(folder.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == [
        "m.csv", "study.toml"]


def test_a_refused_run_option_leaves_the_previous_outputs(tmp_path, orepass):
    """--bind is checked when the recorder starts, after the scenario loads: the old
    result.json and recording.rrd must still be there, and no new file."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text('{"complete": true}')
    (out / "recording.rrd").write_bytes(b"old")
    proc = orepass("run", "test/tiny", "--out", out, "--quiet", "--spawn", "--bind",
                   "not-an-address")
    assert_one_line(proc, "--bind")
    assert (out / "result.json").read_text() == '{"complete": true}'
    assert (out / "recording.rrd").read_bytes() == b"old"
    assert sorted(p.name for p in out.iterdir()) == ["recording.rrd", "result.json"]


def test_an_unreachable_dask_scheduler_is_found_before_compare_json_goes(tmp_path, orepass):
    """Well-formed, but nobody listens (port 9, discard): found by connecting once before
    the earlier output is deleted (about 10 s: distributed's connect timeout)."""
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    out.mkdir()
    (out / "compare.json").write_text('{"earlier": true}')
    proc = orepass("compare", "lopes2019", "--out", out, "--executor", "dask", "--address",
                   "tcp://127.0.0.1:9")
    assert_one_line(proc, "--address", "cannot reach")
    assert (out / "compare.json").read_text() == '{"earlier": true}'
