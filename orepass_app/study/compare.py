"""The model against measurements: residuals, z-scores, one score, and where the model fails.

Each measured value is set against the model's ensemble mean over seeds. Its uncertainty is the
measurement's sigma and the ensemble's standard error together, so z ~ N(0, 1) when the model
is right; a row fails beyond `z_fail(n)` for a file of n values (at least Z_FAIL). Where both
variances are estimated from a few trials or seeds the ratio is mapped through Student's t
(Welch) to the normal z of equal tail probability; an arching fraction is a binomial
proportion whose variance follows from p, so its z stays plain. The score is chi-square per
measured value (about 1 when the model agrees within the uncertainty; the band printed beside
it is the 99% range of that statistic for as many values). Failing rows are grouped by case, quantity, phase (start-up or
steady flow) and direction, and each group gets one sentence saying where in the pass it lies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..engine.geometry import build_geometry, probe_points
from .measurements import QUANTITIES, Measurements
from .model_values import ensemble_value

Z_FAIL = 3.0            # the least |z| that fails: 0.27% of agreeing values lie beyond it
FAMILY_FAIL = 0.01      # the chance that any value of an agreeing file fails by noise alone
BAND_PROBABILITY = 0.99

LABELS = {"flow_velocity": "flow velocity", "probe_velocity": "probe velocity",
          "arched": "arching", "discharge_mass": "discharged mass",
          "discharge_rate": "discharge rate"}
DIRECTIONS = {"flow_velocity": ("model too slow", "model too fast"),
              "probe_velocity": ("model too slow", "model too fast"),
              "arched": ("model arches too rarely", "model arches too often"),
              "discharge_mass": ("model discharges too little", "model discharges too much"),
              "discharge_rate": ("model discharges too slowly", "model discharges too fast")}


@dataclass
class Row:
    case: str
    quantity: str
    probe: int | None
    time: float | None
    measured: float
    sigma: float
    n: int | None            # trials behind sigma; None: a known sigma
    model: float | None
    model_spread: float       # sd over seeds
    model_se: float           # standard error of the ensemble mean
    seeds_valid: int
    seeds: int
    residual: float | None    # model - measured
    z: float | None
    agrees: bool
    phase: str                # start-up | steady flow | whole test
    height: float | None      # the probe's height above the gate, m
    height_fraction: float | None
    line: int
    note: str = ""
    ramp_seeds: int = 0       # seeds whose "steady" speed is the mean of a ramp
    ramp: float | None = None   # their change of speed across the window, over its mean

    @property
    def direction(self) -> str:
        if self.residual is None:
            return "model gives no value"
        slow, fast = DIRECTIONS[self.quantity]
        return fast if self.residual > 0 else slow


@dataclass
class Comparison:
    study: str
    measurements: str
    rows: list[Row]
    score: float | None          # chi-square per measured value
    n_scored: int
    band: tuple[float, float]    # where the score lies with 99% probability if the model agrees
    failures: list[dict]
    seeds: dict[str, int]
    notices: list[str] = field(default_factory=list)
    z_fail: float = Z_FAIL       # |z| beyond this fails, for this many values (z_fail)

    @property
    def systematic(self) -> bool:
        """The score lies above the band an agreeing model reaches, whatever single rows say:
        many small residuals in one direction are a failure too."""
        return self.score is not None and self.score > self.band[1]

    @property
    def agrees(self) -> bool:
        return not self.failures and not self.systematic

    def table(self) -> list[dict]:
        """One row per measured value, worst first (tables.comparison_rows)."""
        from ..tables import comparison_rows

        return comparison_rows(self)

    def to_pandas(self):
        """`table()` as a pandas DataFrame."""
        from ..tables import to_pandas

        return to_pandas(self.table())

    def to_json_dict(self) -> dict:
        return dict(study=self.study, measurements=self.measurements,
                    rows=[dict(asdict(r), direction=r.direction) for r in self.rows],
                    score=dict(chi2_per_value=self.score, values=self.n_scored,
                               band_99=list(self.band), z_fail=self.z_fail),
                    failures=self.failures, seeds=self.seeds, notices=self.notices,
                    systematic=self.systematic, agrees=self.agrees)


def chi2_band(n: int, probability: float = BAND_PROBABILITY) -> tuple[float, float]:
    """Central range of chi-square/n for n values drawn from an agreeing model."""
    from scipy.stats import chi2

    if n < 1:
        return (math.nan, math.nan)
    a = (1 - probability) / 2
    return (float(chi2.ppf(a, n) / n), float(chi2.ppf(1 - a, n) / n))


def z_fail(n: int, family: float = FAMILY_FAIL) -> float:
    """The |z| beyond which one of n values fails: Sidak's per-value level, so that an
    agreeing model fails somewhere in the file with probability `family`, and never below
    Z_FAIL. Why not a fixed 3: among 168 values an agreeing model has a |z| > 3 somewhere in
    37% of files, and a single line beyond 3 then makes a diagnosis "unexplained" by noise
    alone (benchmarks/diagnose_power.py measured it). 5 values: 3.09; 20: 3.48; 168: 4.01."""
    from scipy.stats import norm

    if n < 1:
        return Z_FAIL
    per_value = -math.expm1(math.log1p(-family) / n)         # 1 - (1 - family)^(1/n)
    return max(Z_FAIL, float(norm.isf(per_value / 2)))


def normal_equivalent_z(residual: float, sigma: float, n: int | None, se: float,
                        k: int) -> float:
    """residual / sqrt(sigma^2 + se^2), mapped through Student's t to the z of equal tail
    probability. Both variances are estimated: the file's sigma from its n trials, the
    ensemble's standard error from k seeds (a 6-seed sd is often off by 30%), so the raw ratio
    has heavy tails; the Welch-Satterthwaite degrees of freedom say how heavy. A known sigma
    (n None: the file left n empty) has no such tail, nor has one stated for a single trial
    (n = 1, nothing to estimate a spread from)."""
    from scipy.stats import norm, t

    var = sigma ** 2 + se ** 2
    if var <= 0:
        return math.copysign(math.inf, residual) if residual else 0.0
    ratio = residual / math.sqrt(var)
    terms = []
    for v, dof in ((sigma ** 2, 0 if n is None else n - 1), (se ** 2, k - 1)):
        if v > 0:
            terms.append(v ** 2 / dof if dof >= 1 else 0.0)
    if sum(terms) == 0:
        return ratio
    nu = var ** 2 / sum(terms)
    p = t.sf(abs(ratio), nu)
    return math.copysign(float(-norm.ppf(p)) if p > 0 else math.inf, ratio)


def normal_equivalent_z_array(residual: np.ndarray, sigma, n: list, se2, k) -> np.ndarray:
    """`normal_equivalent_z` over arrays, one measured value per entry of the first axis
    (`n` one per value, None for a known sigma); `se2` and `k` the squared standard error and
    the seeds behind it, broadcast against `residual`. The response surface evaluates many
    candidate means at once with it; the scalar version stays as it was, so compare's z are
    those of every stored figure to the last bit (the two differ by an ulp in 1 of 20,000
    random draws, scipy's array and scalar paths). It calls the special functions under
    scipy.stats' t.sf and norm.ppf directly (stdtr, ndtri): the same numbers without the
    argument checking, which took most of the time."""
    from scipy.special import ndtri, stdtr

    residual = np.asarray(residual, dtype=float)
    tail = (-1,) + (1,) * (residual.ndim - 1)
    sigma2 = np.reshape(np.asarray(sigma, dtype=float) ** 2, tail if np.ndim(sigma) else ())
    dof = np.reshape(np.array([0.0 if x is None else x - 1.0 for x in n]), tail)
    se2 = np.asarray(se2, dtype=float)
    k = np.asarray(k, dtype=float)
    var = sigma2 + se2
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = residual / np.sqrt(var)
        terms = (np.where((sigma2 > 0) & (dof >= 1), sigma2 ** 2 / dof, 0.0)
                 + np.where((se2 > 0) & (k - 1 >= 1), se2 ** 2 / (k - 1), 0.0))
        p = stdtr(var ** 2 / terms, -np.abs(ratio))
        z = np.copysign(np.where(p > 0, -ndtri(p), np.inf), ratio)
    z = np.where(terms == 0, ratio, z)
    return np.where(var <= 0, np.where(residual == 0, 0.0, np.copysign(np.inf, residual)), z)


def _phase(quantity: str, time: float | None, steady_after: float) -> str:
    if time is None:
        return "whole test" if quantity == "arched" else "steady flow"
    return "start-up" if time < steady_after else "steady flow"


def compare(study, measurements: Measurements, ensembles: dict[str, list],
            scatter=None) -> Comparison:
    """Set every measured value against the ensemble of its case. `scatter` (a
    scatter.Scatter) gives the model's seed-to-seed spread where a case ran on one seed."""
    rows = []
    heights = {}
    for case in study.cases:
        geom = build_geometry(case.scenario)
        heights[case.name] = {pid: (y, y / geom.rise) for pid, _, y in
                              probe_points(case.scenario, geom)}
    for m in measurements.rows:
        case = study.case(m.case)
        ev = ensemble_value(ensembles[m.case], m.quantity, m.probe, m.time)
        seeds_for_t, pilot = ev.valid, ""
        if scatter is not None and ev.valid == 1 and m.key in scatter.spread:
            spread, seeds_for_t = scatter.spread[m.key]     # one seed: its error = the spread
            ev = dataclasses.replace(ev, spread=spread, se=spread)
            pilot = f"model scatter from a {seeds_for_t}-seed pilot"
        h = heights[m.case].get(m.probe) if m.probe is not None else None
        if ev.mean is None:
            residual = z = None
            note = f"no model value: {ev.why_missing} in all {ev.total} seeds"
        else:
            residual = ev.mean - m.value
            z = (residual / math.hypot(m.sigma, ev.se) if m.quantity == "arched" else
                 normal_equivalent_z(residual, m.sigma, m.n, ev.se, seeds_for_t))
            note = (f"{ev.total - ev.valid} of {ev.total} seeds gave no value "
                    f"({ev.why_missing})" if ev.valid < ev.total else "")
            if ev.ramps:
                note = "; ".join(x for x in (note, ramp_text(ev.ramps, ev.total, ev.ramp)) if x)
            note = "; ".join(x for x in (note, pilot) if x)
        rows.append(Row(
            case=m.case, quantity=m.quantity, probe=m.probe, time=m.time, measured=m.value,
            sigma=m.sigma, n=m.n, model=ev.mean, model_spread=ev.spread, model_se=ev.se,
            seeds_valid=ev.valid, seeds=ev.total, residual=residual, z=z,
            agrees=False,                              # set below, once n is known
            phase=_phase(m.quantity, m.time, case.scenario.observe.steady_after_s),
            height=h[0] if h else None, height_fraction=h[1] if h else None, line=m.line,
            note=note, ramp_seeds=ev.ramps, ramp=ev.ramp))
    rows.sort(key=lambda r: (-(math.inf if r.z is None else abs(r.z)), r.line))
    scored = [r.z for r in rows if r.z is not None]
    score = float(np.mean(np.square(scored))) if scored else None
    limit = z_fail(len(scored))
    for r in rows:
        r.agrees = r.z is not None and abs(r.z) <= limit
    return Comparison(study=study.name, measurements=measurements.source, rows=rows,
                      score=score, n_scored=len(scored), band=chi2_band(len(scored)),
                      failures=localise(rows, heights),
                      seeds={c: len(v) for c, v in ensembles.items()},
                      notices=list(measurements.notices), z_fail=limit)


def _still(ramp: float) -> str:
    """How a flow that was no steady flow changed across its window."""
    return f"its flow was still {'speeding up' if ramp > 0 else 'slowing down'} across the window"


def ramp_text(ramps: int, seeds: int, ramp: float) -> str:
    """The note of a steady-speed value that was no steady speed in the model."""
    return (f"not steady in the model: {_still(ramp)} in {ramps} of {seeds} seeds (speed "
            f"{100 * ramp:+.0f}% across it), so this is the mean of a ramp")


def region_name(fractions: list[float], all_fractions: list[float]) -> str:
    """Where along the pass a set of probes lies (height above the gate / pass height)."""
    lo, hi = min(fractions), max(fractions)
    if len(fractions) == len(all_fractions) and len(all_fractions) > 2:
        return "the whole pass"
    if lo >= 0.5:
        return "the upper pass"
    if hi < 0.5:
        return "the lower pass"
    return "the middle of the pass" if lo > 0.2 and hi < 0.8 else "along the pass"


def localise(rows: list[Row], heights: dict[str, dict]) -> list[dict]:
    """One group per (case, quantity, phase, direction) among the failing rows, with a
    sentence: which case, which part of the pass, which phase, which quantity, which way."""
    groups: dict[tuple, list[Row]] = {}
    for r in rows:
        if not r.agrees:
            groups.setdefault((r.case, r.quantity, r.phase, r.direction), []).append(r)
    out = []
    for (case, quantity, phase, direction), members in groups.items():
        probes = sorted({r.probe for r in members if r.probe is not None})
        where = ""
        if probes:
            fr = [heights[case][p][1] for p in probes]
            ys = [heights[case][p][0] for p in probes]
            span = (f"probe {probes[0]}" if len(probes) == 1
                    else f"probes {', '.join(map(str, probes))}")
            span_m = (f"{min(ys):.2f}-{max(ys):.2f}" if len(ys) > 1 else f"{ys[0]:.2f}")
            region = region_name(fr, [v[1] for v in heights[case].values()])
            where = f" in {region} ({span}, {span_m} m above the gate)"
        unit = QUANTITIES[quantity].unit
        with_value = [r for r in members if r.model is not None]
        if with_value:
            model = float(np.mean([r.model for r in with_value]))
            meas = float(np.mean([r.measured for r in with_value]))
            rel = f", {100 * (model - meas) / abs(meas):+.0f}%" if meas else ""
            worst = max(with_value, key=lambda r: abs(r.z))
            detail = (f"model {model:.3g} against {meas:.3g} measured{' ' + unit if unit else ''}"
                      f" on average{rel}; worst z = {worst.z:+.1f}")
        else:
            detail = members[0].note
        ramped = [r for r in members if r.ramp_seeds]
        if ramped:
            ramp = float(np.mean([r.ramp for r in ramped]))
            which = "" if len(members) == 1 else f" for {len(ramped)} of these values"
            detail += (f"; not steady in the model{which}: {_still(ramp)} (speed "
                       f"{100 * ramp:+.0f}%), so this is the mean of a ramp")
        sentence = (f"{case}: {LABELS[quantity]}{where} during {phase}: {direction} "
                    f"({len(members)} value{'s' if len(members) > 1 else ''}; {detail}).")
        if phase == "whole test":
            sentence = (f"{case}: {LABELS[quantity]}: {direction} ({len(members)} "
                        f"value{'s' if len(members) > 1 else ''}; {detail}).")
        out.append(dict(case=case, quantity=quantity, phase=phase, direction=direction,
                        probes=probes, lines=sorted(r.line for r in members),
                        sentence=sentence))
    out.sort(key=lambda g: -max((math.inf if r.z is None else abs(r.z))
                                for r in rows if r.line in g["lines"]))
    return out
