"""Measurement files: the tidy CSV contract (README, "Comparing with measurements"), loaded and
checked against a study.

One measured value a row: ``case, quantity, probe, time_s, value, sigma, n``. ``n`` is the
number of trials the sigma was estimated from (their spread: Welch's t with n - 1 degrees of
freedom), or empty when the sigma is known (an instrument's stated uncertainty: no t tail).
Lines starting with ``#`` are comments (a file can carry its own assumptions). Columns a user
added (a note, an operator) are kept out of the comparison with a notice. Every error names the
file, the line, the column and what was expected.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError, printable
from ..paths import check_path

COLUMNS = ("case", "quantity", "probe", "time_s", "value", "sigma", "n")


@dataclass(frozen=True)
class Quantity:
    name: str
    unit: str
    probe: str          # "required" | "optional" | "never"
    time: bool          # a value at a time since the gate opened
    lo: float
    hi: float
    meaning: str


QUANTITIES = {q.name: q for q in (
    Quantity("flow_velocity", "m/s", "optional", False, -math.inf, math.inf,
             "mean steady downward speed; empty probe: averaged over the probes"),
    Quantity("probe_velocity", "m/s", "required", True, -math.inf, math.inf,
             "downward speed at one probe and time"),
    Quantity("arched", "", "never", False, 0.0, 1.0,
             "fraction of trials in which a stable arch stopped the flow"),
    Quantity("discharge_mass", "kg", "never", True, 0.0, math.inf,
             "cumulative mass out of the gate at a time"),
    Quantity("discharge_rate", "kg/s", "never", False, 0.0, math.inf,
             "steady mass flow rate out of the gate"),
)}


@dataclass(frozen=True)
class Measurement:
    case: str
    quantity: str
    probe: int | None
    time: float | None      # s since the gate opened
    value: float
    sigma: float
    n: int | None           # trials the sigma was estimated from; None: the sigma is known
    line: int

    @property
    def key(self) -> tuple:
        return (self.case, self.quantity, self.probe, self.time)


@dataclass(frozen=True)
class Measurements:
    source: str
    rows: tuple[Measurement, ...]
    notices: tuple[str, ...] = ()

    def for_case(self, case: str) -> list[Measurement]:
        return [m for m in self.rows if m.case == case]


def _float(where: str, col: str, text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InputError(where, f"column {col}", f"'{text}' is not a number") from None
    if not math.isfinite(x):
        raise InputError(where, f"column {col}", f"'{text}' is not a finite number")
    return x


def _row(where: str, rec: dict, study, probes_of: dict, line: int) -> Measurement:
    case = rec["case"].strip()
    if case not in probes_of:
        raise InputError(where, "column case", f"unknown case '{case}' (the study's cases: "
                                               f"{', '.join(probes_of)})")
    qname = rec["quantity"].strip()
    if qname not in QUANTITIES:
        raise InputError(where, "column quantity", f"unknown quantity '{qname}' (allowed: "
                                                   f"{', '.join(QUANTITIES)})")
    q = QUANTITIES[qname]
    probe_text, time_text = rec["probe"].strip(), rec["time_s"].strip()
    probe = None
    if probe_text:
        if q.probe == "never":
            raise InputError(where, "column probe", f"must be empty for {qname} (a whole-test "
                                                    f"value)")
        try:
            probe = int(probe_text)
        except ValueError:
            raise InputError(where, "column probe", f"'{probe_text}' is not a probe id (an "
                                                    f"integer)") from None
        if probe not in probes_of[case]:
            raise InputError(where, "column probe", f"unknown probe {probe} in case '{case}' "
                             f"(its probes: {', '.join(map(str, probes_of[case]))})")
    elif q.probe == "required":
        raise InputError(where, "column probe", f"missing: {qname} needs a probe id")
    time = None
    if time_text:
        if not q.time:
            raise InputError(where, "column time_s", f"must be empty for {qname} (not a value "
                                                     f"at a time)")
        time = _float(where, "time_s", time_text)
        cap = study.case(case).scenario.procedure.flow_time_s
        if not 0 <= time <= cap:
            raise InputError(where, "column time_s", f"{time:g} s is beyond the run: case "
                             f"'{case}' flows from 0 to {cap:g} s after the gate opens "
                             f"(its scenario's procedure.flow_time_s)")
    elif q.time:
        raise InputError(where, "column time_s", f"missing: {qname} is a value at a time "
                                                 f"(seconds since the gate opened)")
    value = _float(where, "value", rec["value"].strip())
    if not q.lo <= value <= q.hi:
        what = "a fraction" if qname == "arched" else f"{qname}"
        raise InputError(where, "column value", f"{value:g} is outside [{q.lo:g}, {q.hi:g}] "
                                                f"({what}{', ' + q.unit if q.unit else ''})")
    sigma = _float(where, "sigma", rec["sigma"].strip())
    if sigma <= 0:
        raise InputError(where, "column sigma", f"{sigma:g} must be > 0 (the one-sigma "
                         f"uncertainty of the value; give your best estimate, never 0)")
    n_text = rec["n"].strip()
    if not n_text:          # no trial count: the sigma is known (an instrument's, stated)
        return Measurement(case, qname, probe, time, value, sigma, None, line)
    try:
        n = int(n_text)
    except ValueError:
        raise InputError(where, "column n", f"'{n_text}' is not a trial count (an integer "
                                            f">= 1, or empty for a known sigma)") from None
    if n < 1:
        raise InputError(where, "column n", f"{n} must be >= 1 (the number of trials behind "
                                            f"the value)")
    return Measurement(case, qname, probe, time, value, sigma, n, line)


def load_measurements(path: str | Path, study) -> Measurements:
    """Read and check a measurement CSV against `study` (its cases, probes and run times)."""
    from ..engine.geometry import build_geometry, probe_points

    source = str(path)
    path = check_path(path, "file", source)
    if not path.is_file():
        raise InputError(source, "file", "not found (a measurement CSV with columns "
                                         f"{', '.join(COLUMNS)})")
    try:
        # utf-8-sig: a byte-order mark (Excel's "CSV UTF-8") is dropped, not read as part
        # of the first column's name
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(source, "file", f"cannot be read as UTF-8 text ({exc})") from None
    numbered = [(i + 1, ln) for i, ln in enumerate(lines)
                if ln.strip() and not ln.lstrip().startswith("#")]
    if not numbered:
        raise InputError(source, "file", f"empty: expected a header line "
                                         f"{','.join(COLUMNS)} and one row per measured value")
    try:        # a field over csv.field_size_limit(), say: csv.Error, not a traceback
        parsed = list(csv.reader([ln for _, ln in numbered]))
    except csv.Error as exc:
        raise InputError(source, "file", f"not a valid CSV ({exc})") from None
    header_line = numbered[0][0]
    header = [h.strip() for h in parsed[0]] if parsed else []
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise InputError(f"{source}:{header_line}", "header",
                         f"missing column(s) {', '.join(missing)} (expected "
                         f"{','.join(COLUMNS)}; extra columns are allowed)")
    dupes = {h for h in header if header.count(h) > 1}
    if dupes:
        raise InputError(f"{source}:{header_line}", "header",
                         f"column(s) {', '.join(sorted(dupes))} appear more than once")
    extra = [h for h in header if h not in COLUMNS]
    notices = ([printable(f"{source}: column(s) {', '.join(extra)} not part of the contract: "
                          f"ignored")]
               if extra else [])
    probes_of = {c.name: [pid for pid, _, _ in probe_points(c.scenario,
                                                             build_geometry(c.scenario))]
                 for c in study.cases}
    rows, seen = [], {}
    for (line, _), fields in zip(numbered[1:], parsed[1:]):
        where = f"{source}:{line}"
        if len(fields) != len(header):
            raise InputError(where, "row", f"{len(fields)} fields, the header has "
                                           f"{len(header)}")
        m = _row(where, dict(zip(header, fields)), study, probes_of, line)
        if m.key in seen:
            raise InputError(where, "row", f"the same value (case {m.case}, {m.quantity}, "
                             f"probe {m.probe}, time {m.time}) is already on line "
                             f"{seen[m.key]}")
        seen[m.key] = line
        rows.append(m)
    if not rows:
        raise InputError(source, "file", "has a header but no measured values")
    return Measurements(source, tuple(rows), tuple(notices))


def write_measurements(path: str | Path, rows, header_comment: str = "") -> None:
    """Write rows in the contract format (atomically: a reader never sees half a file)."""
    from ..recording.atomic import atomic_path

    with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        for ln in header_comment.splitlines():
            fh.write(f"# {ln}\n".replace("# \n", "#\n"))
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for m in rows:
            w.writerow([m.case, m.quantity, "" if m.probe is None else m.probe,
                        "" if m.time is None else f"{m.time:g}", f"{m.value:.6g}",
                        f"{m.sigma:.6g}", "" if m.n is None else m.n])


def load_study_and_measurements(study_ref: str | Path, measurements: str | Path | None):
    """The study and the measurement file to judge it by (one given wins over the study's)."""
    from .study_file import load_study

    study = load_study(study_ref)
    path = measurements if measurements is not None else study.measurements
    if path is None:
        raise InputError(study.source, "study.measurements", "the study names no measurement "
                         "file: add measurements = \"FILE.csv\" or pass --measurements FILE")
    return study, load_measurements(path, study)


def one_seed_notice(study, seeds: int | None) -> str | None:
    """A case run on one seed has no scatter of its own: the model's chaotic seed-to-seed
    variation is then estimated from a pilot of the model as given (study/scatter.py), not
    taken as 0. Said once, before the runs."""
    from .scatter import PILOT_SEEDS, one_seed_cases

    single = one_seed_cases(study, seeds)
    if not single:
        return None
    return (f"one seed for {', '.join(single)}: the model's own seed-to-seed scatter there is "
            f"estimated from a {PILOT_SEEDS}-seed pilot of the model as given "
            f"({PILOT_SEEDS - 1} more runs per case) and taken for every candidate; "
            f"--seeds 2 or more measures it for each model")
