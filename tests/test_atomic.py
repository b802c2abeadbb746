"""The one atomic-write helper: a reader never sees half a file; a cut-short recording keeps
its `.partial` name, any other temporary file goes."""

from __future__ import annotations

import pytest

from orepass_app.errors import InputError, OutputError
from orepass_app.recording.atomic import atomic_path, prepare_out_dir, write_text_atomic


def test_renamed_when_complete(tmp_path):
    write_text_atomic(tmp_path / "a.txt", "whole")
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    assert (tmp_path / "a.txt").read_text() == "whole"


@pytest.mark.parametrize("keep, left", [(False, []), (True, ["r.rrd.partial"])])
def test_an_interrupt_leaves_no_final_file(tmp_path, keep, left):
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "r.rrd", ".partial", keep_partial=keep) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == left


def test_prepare_out_dir_removes_stale_results_and_names_a_bad_directory(tmp_path):
    (tmp_path / "compare.json").write_text("{}")
    prepare_out_dir(tmp_path, "compare.json")
    assert not (tmp_path / "compare.json").exists()
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="--out: .*cannot use as output directory"):
        prepare_out_dir(tmp_path / "file" / "sub")


def test_a_file_its_check_rejects_is_removed_and_the_earlier_one_kept(tmp_path):
    """atomic_path(verify=...): how a recording whose writer thread failed silently (no rerun
    footer) never replaces the previous one; a whole file is renamed as before."""
    from orepass_app.recording.rrd_whole import FOOTER_MAGIC, rrd_problem

    path = tmp_path / "x.rrd"
    path.write_bytes(b"earlier")
    with pytest.raises(OutputError, match="without rerun's footer.*not renamed"):
        with atomic_path(path, ".partial", keep_partial=True, verify=rrd_problem) as tmp:
            tmp.write_bytes(b"\0" * 1000)               # cut short: no footer
    assert path.read_bytes() == b"earlier" and not (tmp_path / "x.rrd.partial").exists()
    with atomic_path(path, ".partial", keep_partial=True, verify=rrd_problem) as tmp:
        tmp.write_bytes(b"\0" * 1000 + FOOTER_MAGIC + b"\0" * 8)
    assert path.read_bytes().startswith(b"\0") and rrd_problem(path) is None
