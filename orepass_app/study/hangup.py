"""The hang-up design chart: P(hang-up) against D/d on the short seed pass, disks and angular.

The question mining engineers ask of an ore pass: how often does it hang up for a given pass
width D over the largest fragment size d? Hambley (1987, "Design of ore pass systems for
underground mines", CIM Bulletin 80 (897)) answers in words, for interlocking arches of coarse
fragments: D/d < 3 "very high; almost certain no flow", 3 < D/d < 5 "often; flow uncertain",
D/d > 5 "very low; almost certain flow". The chart puts simulated probabilities over those
three bands.

Each point is `seeds` runs of scenarios/validation/clog_pass.toml (the seed's pass shortened to
0.6 m, 120 mm wide at 75.06 deg) through `validation.clogging.pass_case`: the largest size
d = 120 mm / (D/d), the smallest 19/25 of it (gravel2's range), enough grains to fill the pass.
A hang-up is the arch detector's verdict (`RunResult.arched`: nothing discharged for
arch_window_s while the bed is at rest, within flow_time_s of the opening). P is the fraction
of seeds that hung up, with a Wilson score 95 % interval; a run that left the valid range
(`FailedRun`) is counted apart, never as a hang-up or a flow.

Shapes: angularity 0 is the disk model; any other angularity a gives polygon grains
(`[particles] shape = "polygon"`, `angularity = a`, the scenario's vertex and elongation
distributions), sized by sieve size (minimum Feret width), so d keeps its meaning.

The runs go through `runs.executors.run_jobs`: a process pool (or Dask), the run cache, and
results in job order, whatever the order they finish in.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from ..engine.scenario import Scenario, load_scenario
from ..errors import InputError
from ..runs.executors import FailedRun, Job, run_jobs
from ..recording.atomic import prepare_out_dir, write_json_atomic
from ..runs.settings import RunSettings
from ..validation.clogging import (ALMOST_CERTAIN, HAMBLEY, HAMBLEY_SIZE_RATIO, PASS,
                                   pass_case, wilson_interval)

DEFAULT_RATIOS = (2.5, 3.0, 4.0, 5.0, 6.0)
DEFAULT_SEEDS = 8
DEFAULT_ANGULARITIES = (0.0, 0.8)        # disks, and the scenario default angularity
MIN_RATIO, MAX_RATIO = 2.0, 12.0         # below 2 a polygon's generation cell (two sieve
                                         # sizes wide) no longer fits the 120 mm pass
RARE = round(1.0 - ALMOST_CERTAIN, 12)   # 0.2 exactly (1 - 0.8 is 0.19999999999999996)
# Hambley's bands as probabilities of a hang-up (the words' translation of clogging.py)
BANDS = (("no flow", 0.0, 3.0, (ALMOST_CERTAIN, 1.0),
          "D/d < 3: very high, almost certain no flow"),
         ("uncertain", 3.0, 5.0, (RARE, ALMOST_CERTAIN), "3 < D/d < 5: often, flow uncertain"),
         ("flow", 5.0, float("inf"), (0.0, RARE), "D/d > 5: very low, almost certain flow"))


@dataclass(frozen=True)
class HangupChart:
    """What `hangup_chart` wrote and the table behind it."""

    table: dict
    png: Path
    json: Path
    rrd: Path | None
    wall_time_s: float


def hambley_band(ratio: float) -> tuple[str, tuple[float, float], str]:
    """Hambley's band at a D/d: (name, P(hang-up) band, words). The limits 3 and 5 belong to
    the middle band ("flow uncertain"), the cautious reading of his strict inequalities."""
    for name, lo, hi, band, words in BANDS:
        if lo <= ratio < hi or (name == "uncertain" and ratio == hi):
            return name, band, words
    raise ValueError(f"D/d {ratio} outside every band")      # pragma: no cover - bands tile


def shape_label(angularity: float) -> str:
    return "disks" if angularity == 0 else f"angular (a = {angularity:g})"


def shaped(base: Scenario, angularity: float) -> Scenario:
    """The base scenario with disks (angularity 0) or polygons of that angularity."""
    if angularity == 0:
        return base.with_overrides(particles=dict(shape="disk"))
    return base.with_overrides(particles=dict(shape="polygon", angularity=float(angularity)))


def seed_list(seeds: int | Iterable[int]) -> list[int]:
    """`8` means seeds 1..8; an iterable is taken as given."""
    return list(range(1, int(seeds) + 1)) if isinstance(seeds, (int, np.integer)) \
        else [int(s) for s in seeds]


def check_inputs(ratios: Sequence[float], seeds: list[int],
                 angularities: Sequence[float]) -> None:
    """One-line errors naming the option and the allowed range."""
    if not ratios:
        raise InputError("", "--ratios", "give at least one D/d")
    for q in ratios:
        if not MIN_RATIO <= q <= MAX_RATIO:
            raise InputError("", "--ratios", f"D/d {q:g} outside [{MIN_RATIO:g}, "
                                             f"{MAX_RATIO:g}] (the 120 mm short seed pass)")
    if not seeds or min(seeds) < 0:
        raise InputError("", "--seeds", "need at least one seed, each >= 0")
    if not angularities:
        raise InputError("", "--angularities", "give at least one angularity (0 = disks)")
    for a in angularities:
        if not 0.0 <= a <= 1.0:
            raise InputError("", "--angularities", f"{a:g} outside [0, 1] (0 = disks, "
                                                   f"1 = sharp corners)")


def hangup_jobs(ratios: Sequence[float], seeds: list[int], angularities: Sequence[float],
                base: Scenario | None = None) -> tuple[list[Job], list[tuple[float, float]]]:
    """One job per (angularity, D/d, seed), the costliest (fine grains, angular) first so the
    pool's last jobs are short; keys[i] = (angularity, D/d) of jobs[i]."""
    base = base or load_scenario(PASS)
    jobs, keys = [], []
    for a in sorted(angularities, reverse=True):
        shaped_base = shaped(base, a)
        for q in sorted(ratios, reverse=True):
            sc = pass_case(shaped_base, q)
            sc = dataclasses.replace(sc, name=f"{sc.name}_a{a:g}")
            for s in seeds:
                jobs.append(Job(sc, s))
                keys.append((float(a), float(q)))
    return jobs, keys


def point_stats(ratio: float, results: list) -> dict:
    """P(hang-up) at one D/d for one shape: runs that left the valid range are counted apart."""
    done = [r for r in results if not isinstance(r, FailedRun)]
    n, k = len(done), sum(bool(r.arched) for r in done)
    lo, hi = wilson_interval(k, n)
    name, band, words = hambley_band(ratio)
    p = k / n if n else None
    return dict(ratio=ratio, n=n, hung=k, p=p, ci95=[lo, hi], failed=len(results) - n,
                hambley=name, band=list(band), in_band=None if p is None else
                bool(band[0] <= p <= band[1]),
                hung_seeds=[r.seed for r in done if r.arched],
                arch_heights_m=[round(r.arch["height"], 3) for r in done
                                if r.arched and r.arch],
                arched_without_chain=sum(bool(r.arched and not r.arch) for r in done),
                n_in_pass=[r.n_particles for r in done],
                overfilled=all(r.n_generated > r.n_particles for r in done),
                flow_time_s=[round(r.flow_time, 2) for r in done])


def hangup_table(keys: list[tuple[float, float]], results: list, *,
                 scenario: str = "validation/clog_pass") -> dict:
    """The chart's table from (angularity, D/d) keys and their results (any order)."""
    groups: dict[tuple[float, float], list] = {}
    for key, r in zip(keys, results):
        groups.setdefault(key, []).append(r)
    curves = []
    for a in sorted({k[0] for k in keys}):
        ratios = sorted(q for (aa, q) in groups if aa == a)
        curves.append(dict(label=shape_label(a), shape="disk" if a == 0 else "polygon",
                           angularity=a,
                           points=[point_stats(q, groups[(a, q)]) for q in ratios]))
    return dict(scenario=scenario, d="largest sieve size (120 mm / (D/d))",
                size_ratio=HAMBLEY_SIZE_RATIO, hang_up="RunResult.arched (arch detector)",
                interval="Wilson score 95 %", reference=HAMBLEY,
                bands=[dict(name=n, ratio_from=lo, ratio_to=None if hi == float("inf") else hi,
                            p_band=list(b), words=w) for n, lo, hi, b, w in BANDS],
                curves=curves)


def curve(table: dict, angularity: float) -> dict:
    """One shape's curve of the table."""
    return next(c for c in table["curves"] if c["angularity"] == angularity)


def point(table: dict, angularity: float, ratio: float) -> dict:
    """One shape's point at one D/d."""
    return next(p for p in curve(table, angularity)["points"] if p["ratio"] == ratio)


def run_hangup(ratios: Sequence[float] = DEFAULT_RATIOS,
               seeds: int | Iterable[int] = DEFAULT_SEEDS,
               angularities: Sequence[float] = DEFAULT_ANGULARITIES, *,
               settings: RunSettings = RunSettings(),
               on_done: Callable | None = None,
               base: Scenario | None = None) -> tuple[dict, list, list]:
    """Run every (shape, D/d, seed) and tabulate: (table, jobs, results)."""
    seeds = seed_list(seeds)
    ratios = [float(q) for q in ratios]
    angularities = [float(a) for a in angularities]
    check_inputs(ratios, seeds, angularities)
    jobs, keys = hangup_jobs(ratios, seeds, angularities, base)
    results = run_jobs(jobs, settings, on_done=on_done)
    table = hangup_table(keys, results, scenario=(base.name if base else
                                                  "validation/clog_pass"))
    table["seeds"] = seeds
    return table, jobs, results


def representative_arched(jobs: list[Job], results: list) -> int | None:
    """The job to show in the recording: an arched run of the most angular shape at its
    largest arching D/d (the most telling hang-up); disks if no angular run arched."""
    best, best_key = None, None
    for i, (job, r) in enumerate(zip(jobs, results)):
        if isinstance(r, FailedRun) or not r.arched:
            continue
        p = job.scenario.particles
        key = (p.angularity if p.shape == "polygon" else 0.0,
               job.scenario.geometry.width_mm / p.size_max_mm, -job.seed)
        if best_key is None or key > best_key:
            best, best_key = i, key
    return best


def hangup_chart(ratios: Sequence[float] = DEFAULT_RATIOS,
                 seeds: int | Iterable[int] = DEFAULT_SEEDS,
                 angularities: Sequence[float] = DEFAULT_ANGULARITIES,
                 out_dir: str | Path = ".", settings: RunSettings = RunSettings(), *,
                 on_done: Callable | None = None, base: Scenario | None = None,
                 recording: bool = True, name: str = "hangup") -> HangupChart:
    """Run the chart and write OUT/<name>.png, OUT/<name>.json and (with `recording`)
    OUT/<name>.rrd: the curves as series and one arched run replayed (same seed, same run)."""
    t0 = time.perf_counter()
    out = prepare_out_dir(Path(out_dir), f"{name}.json", f"{name}.png", f"{name}.rrd")
    table, jobs, results = run_hangup(ratios, seeds, angularities, settings=settings,
                                      on_done=on_done, base=base)
    png = out / f"{name}.png"
    plot_chart(table, png)
    pick = representative_arched(jobs, results) if recording else None
    shown = None if pick is None else jobs[pick]
    if recording:
        table["recorded_run"] = None if shown is None else dict(
            scenario=shown.scenario.name, seed=shown.seed)
    table["wall_time_s"] = round(time.perf_counter() - t0, 1)    # the runs and the plot
    path = out / f"{name}.json"
    write_json_atomic(path, table)      # the numbers first: a full disk keeps them
    rrd = None
    if recording:
        from ..engine.simulation import run
        from ..recording.hangup_recording import hangup_recording

        rrd = out / f"{name}.rrd"
        with hangup_recording(rrd, table, shown is not None) as recorder_for:
            if shown is not None:       # the same run again (same seed, same result), drawn
                run(shown.scenario, shown.seed, recorder=recorder_for(shown.scenario))
    return HangupChart(table=table, png=png, json=path, rrd=rrd,
                       wall_time_s=time.perf_counter() - t0)


# -- the figure ---------------------------------------------------------------------------------

BAND_COLOURS = {"no flow": "tab:red", "uncertain": "tab:orange", "flow": "tab:green"}


def plot_chart(table: dict, path: Path, title: str | None = None) -> str:
    """P(hang-up) with Wilson 95 % bars per shape over Hambley's three shaded regions."""
    from ..validation.plots import plt, save_figure

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ratios = [p["ratio"] for c in table["curves"] for p in c["points"]]
    x0, x1 = min(min(ratios) - 0.5, 2.0), max(max(ratios) + 0.5, 6.5)
    fig, ax = plt.subplots(figsize=(10, 4.5), dpi=100)
    for b in table["bands"]:
        lo, hi = max(b["ratio_from"], x0), min(b["ratio_to"] or x1, x1)
        ax.axvspan(lo, hi, color=BAND_COLOURS[b["name"]], alpha=0.10)
        ax.fill_between([lo, hi], *b["p_band"], color=BAND_COLOURS[b["name"]], alpha=0.18,
                        label=f"Hambley: {b['words']}")
    n = len(table["curves"])
    for i, c in enumerate(table["curves"]):
        pts = [p for p in c["points"] if p["p"] is not None]
        q = np.array([p["ratio"] for p in pts]) + 0.06 * (i - (n - 1) / 2)
        p = np.array([p["p"] for p in pts])
        lo = np.array([pp["ci95"][0] for pp in pts])
        hi = np.array([pp["ci95"][1] for pp in pts])
        ax.errorbar(q, p, yerr=[p - lo, hi - p], fmt="o-", capsize=4,
                    label=f"{c['label']}, Wilson 95 % ({pts[0]['n'] if pts else 0} seeds)")
    ax.set_xlim(x0, x1)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("D / d (pass width / largest size)")
    ax.set_ylabel("P(hang-up)")
    ax.set_title(title or "Hang-up chart: short seed pass (0.6 m, 120 mm, 75.06 deg)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(fig, path)
