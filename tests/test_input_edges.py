"""Input at the edges: what Excel, a terminal, a shell and a user's module actually hand over.

A byte-order mark, control codes in a CSV cell, an empty `--out`, a name longer than the file
system allows, an effects file that exits or takes a built-in's name: each is read, escaped or
refused with the one-line contract (exit 2, file, field, what is allowed), never a traceback.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from orepass_app.cli.base import cell
from orepass_app.errors import InputError
from orepass_app.study.measurements import load_measurements
from orepass_app.study.study_file import load_study
from test_input_errors import assert_one_line

REPO = Path(__file__).resolve().parent.parent
LOPES = REPO / "scenarios" / "lopes2019"
LONG = "n" * 300
ESC = "\x1b"


def _rows(m):
    return [(r.case, r.quantity, r.probe, r.time, r.value, r.sigma, r.n) for r in m.rows]


def test_a_csv_with_a_byte_order_mark_is_read(tmp_path):
    text = (LOPES / "measurements.csv").read_text(encoding="utf-8")
    bom = tmp_path / "excel.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode("utf-8"))
    study = load_study(LOPES / "study.toml")
    plain = load_measurements(LOPES / "measurements.csv", study)
    assert _rows(load_measurements(bom, study)) == _rows(plain)


def _csv(tmp_path, row: str, header: str = "case,quantity,probe,time_s,value,sigma,n") -> Path:
    path = tmp_path / "m.csv"
    path.write_text(f"{header}\n{row}\n", encoding="utf-8")
    return path


def test_control_codes_in_a_csv_value_are_escaped_in_the_error(tmp_path):
    path = _csv(tmp_path, f"{ESC}[2J{ESC}]0;owned\x07,flow_velocity,,,0.3,0.03,3")
    with pytest.raises(InputError) as exc:
        load_measurements(path, load_study(LOPES / "study.toml"))
    msg = str(exc.value)
    assert ESC not in msg and "\x07" not in msg
    assert "\\x1b[2J\\x1b]0;owned\\x07" in msg and "column case" in msg


def test_control_codes_never_reach_the_terminal_from_the_cli(tmp_path, orepass):
    path = _csv(tmp_path, f"gravel1{ESC}[31m,flow_velocity,,,0.3,0.03,3")
    proc = orepass("compare", "lopes2019", "--measurements", path, "--seeds", "1")
    assert_one_line(proc, "column case", "\\x1b[31m")
    assert ESC not in proc.stderr + proc.stdout


def test_control_codes_in_an_extra_column_name_are_escaped_in_the_notice(tmp_path):
    path = _csv(tmp_path, "gravel1,flow_velocity,,,0.3,0.03,3,x",
                header=f"case,quantity,probe,time_s,value,sigma,n,note{ESC}[2J")
    m = load_measurements(path, load_study(LOPES / "study.toml"))
    assert m.notices and ESC not in m.notices[0] and "note\\x1b[2J" in m.notices[0]


def test_table_cells_escape_control_codes_and_markup():
    import io

    from rich.console import Console
    from rich.table import Table

    buf = io.StringIO()
    table = Table("case")
    table.add_row(cell(f"{ESC}[31m[red]gravel\u202e1"))
    Console(file=buf, width=80, force_terminal=True, color_system="standard").print(table)
    shown = buf.getvalue()
    assert "\\x1b[31m[red]gravel\\u202e1" in shown      # shown as written, not obeyed
    assert "\u202e" not in shown and f"{ESC}[31m" not in shown


def test_empty_out_is_an_input_error_and_writes_nothing(tmp_path, orepass):
    proc = orepass("run", "test/tiny", "--out", "", "--quiet", "--flow-time", "0.05",
                   cwd=tmp_path)
    assert_one_line(proc, "--out", "empty")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, needle", [
    (("run", f"{LONG}.toml"), "file"),
    (("run", "test/tiny", "--out", f"{LONG}/out", "--quiet"), "--out"),
    (("run", "test/tiny", "--effects-module", f"{LONG}.py"), "--effects-module"),
    (("compare", f"{LONG}.toml"), "file"),
    (("compare", "lopes2019", "--measurements", f"{LONG}.csv"), "file"),
    (("synth", "quick", "--csv", f"{LONG}.csv"), "--csv"),
    (("synth", "quick", "--out", LONG), "--out"),
])
def test_a_name_over_255_bytes_is_one_line(args, needle, orepass, tmp_path):
    proc = orepass(*args, cwd=tmp_path)
    assert_one_line(proc, needle, "at most 255 bytes")


def _module(tmp_path, body: str) -> Path:
    path = tmp_path / "mine.py"
    path.write_text("from orepass_app.effects import Effect, Param, register\n" + body)
    return path


def test_an_effects_module_that_exits_at_import_is_an_error(tmp_path, orepass):
    path = _module(tmp_path, "import sys\nsys.exit(0)\n")
    proc = orepass("run", "test/tiny", "--effects-module", path, "--out", tmp_path / "o",
                   "--flow-time", "0.05", "--quiet")
    assert_one_line(proc, str(path), "--effects-module", "sys.exit(0)")
    assert not (tmp_path / "o").exists()


def test_an_effects_module_taking_a_built_in_name_is_refused(tmp_path, orepass):
    path = _module(tmp_path, '''
@register
class Sticky(Effect):
    name = "cohesion"
    summary = "not the built-in one"
    params = {"gamma": Param(off=0.0, lo=0.0, hi=1.0, unit="N/m", meaning="x")}
''')
    proc = orepass("run", "test/tiny", "--effects-module", path, "--out", tmp_path / "o",
                   "--flow-time", "0.05", "--quiet")
    assert_one_line(proc, str(path), "'cohesion'", "built-in effect's", "another name")
