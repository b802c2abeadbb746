"""Where does the surface search's fit go wrong: the interpolation, or the grid's two seeds?

For one hidden effect on the quick study (the measurement file of `orepass synth quick --hide
EFFECT:param=value --noise 0.02 --csv FILE`), the fitted effect's coarse grid and the baseline
are evaluated on half the seeds and on all of them (through the run cache: after a diagnosis
these are cache hits), and the surface fit is made from each with the shape-preserving
interpolation diagnose's surface search uses (PCHIP) and with a quadratic through the same
three points. Printed: each grid point's chi-square at both seed counts and the four fits.

    orepass synth quick --hide plate_friction:mu_p=0.01 --noise 0.02 --csv /tmp/plate.csv
    python benchmarks/surface_interpolation.py plate_friction mu_p /tmp/plate.csv
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orepass_app.effects import EffectSpec, get_effect  # noqa: E402
from orepass_app.runs.cache import RunCache  # noqa: E402
from orepass_app.runs.settings import RunSettings  # noqa: E402
from orepass_app.study import response_surface  # noqa: E402
from orepass_app.study.diagnose import GRID_POINTS, search_grid  # noqa: E402
from orepass_app.study.evaluate import Evaluator  # noqa: E402
from orepass_app.study.measurements import load_study_and_measurements  # noqa: E402
from orepass_app.study.objective import chi2_total  # noqa: E402


class Quadratic:
    """The quadratic through three points, with PchipInterpolator's call signature."""

    def __init__(self, x, y, axis=1):
        self.coef = np.polyfit(x, np.asarray(y).T, 2)

    def __call__(self, u):
        return (np.vander(u, 3) @ self.coef).T


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("effect")
    ap.add_argument("param")
    ap.add_argument("measurements", type=Path)
    ap.add_argument("--study", default="quick")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    study, meas = load_study_and_measurements(a.study, a.measurements)
    p = get_effect(a.effect).params[a.param]
    xs = sorted(set(search_grid(p, GRID_POINTS) + [p.off]))
    models = [(() if x == p.off else (EffectSpec.of(a.effect, {a.param: x}),), None)
              for x in xs]
    ev = Evaluator(study, meas, RunSettings(workers=a.workers, cache=RunCache()), seeds=a.seeds)
    views = {"all seeds": ev, "half the seeds": ev.screening(reused=False) or ev}
    cmps = {label: view.many(models) for label, view in views.items()}
    full = dict(cmps["all seeds"][0].seeds)
    print(f"{a.effect}.{a.param} grid and off: {', '.join(f'{x:.4g}' for x in xs)}")
    for label, c in cmps.items():
        print(f"  chi-square at {label}: {', '.join(f'{chi2_total(x):.1f}' for x in c)}")
    pchip = response_surface.PchipInterpolator
    for name, interp in (("pchip", pchip), ("quadratic", Quadratic)):
        response_surface.PchipInterpolator = interp
        try:
            for label, c in cmps.items():
                f = response_surface.surface_fit(xs, c, full, p.acts_over_decades)
                print(f"  {name:9s} from {label}: {a.param} = {f.value:.4g} +- {f.sigma:.2g} "
                      f"(predicted chi-square {f.chi2:.1f}, interval {f.interval[0]:.4g}-"
                      f"{f.interval[1]:.4g})")
        finally:
            response_surface.PchipInterpolator = pchip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
