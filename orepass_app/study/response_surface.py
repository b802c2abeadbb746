"""A candidate's fit from its coarse grid alone: each measured value's response to the
parameter, interpolated through the three grid points around the best one, and the
chi-square that response predicts at the study's full seeds, minimised between the best
point's neighbours.

Why not a search on chi-square itself (the golden-section refinement diagnose used before):
every refinement point is a whole evaluation, and chi-square, a sum over every value of the
file, is noisy (the DEM is chaotic), so a search on it spends 4-6 evaluations per candidate
on noise. The values themselves change smoothly with the parameter, each with noise of its own
that the interpolation does not add up, so the grid already says where the minimum lies; the
grid can then run on half the seeds, and the fit is evaluated once, on all of them
(diagnose's final evaluation, whose numbers the verdict uses).

The uncertainty is the curvature of the predicted chi-square (delta chi^2 = 1) and the
scatter of the fit when the grid's means are redrawn within their standard errors and the
fit made again, the choice of the best grid point included (a parametric bootstrap, from a
seeded generator), added in quadrature: a grid on two seeds places the minimum less well
than the data alone would. Two seeds also estimate a value's seed variance poorly (one
degree of freedom), so each point's is pooled with its neighbours' before any of this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from .compare import Comparison, normal_equivalent_z_array
from .objective import MISSING_Z

DENSE = 121             # points the predicted chi-square is evaluated at, between the ends
REDRAWS = 100           # bootstrap redraws of the grid's means
REDRAW_SEED = 20261218  # the bootstrap's generator: the same grid, the same uncertainty


@dataclass
class SurfaceFit:
    value: float            # the parameter at the predicted minimum
    sigma: float            # one sigma
    chi2: float             # the predicted chi-square there, at the full seeds
    interval: tuple[float, float]   # where the minimum was looked for


def surface_fit(xs: list[float], cmps: list[Comparison], full_seeds: dict[str, int],
                log_ok: bool) -> SurfaceFit:
    """The minimum of the chi-square predicted from comparisons `cmps` at parameter values
    `xs` (ascending, at least three), for an ensemble of `full_seeds[case]` seeds per case.
    `log_ok`: the parameter acts over decades, so interpolate in log where all three points
    are positive. The value returned lies in the interval searched, its ends exactly."""
    if len(xs) < 3 or len(xs) != len(cmps) or list(xs) != sorted(xs):
        raise ValueError("surface_fit needs three or more ascending points, one comparison each")
    table = _Table(cmps, full_seeds)
    win = _Window(table, [float(x) for x in xs], table.mean, log_ok)
    u_best, chi_best, chi = win.minimum(table.mean)
    value = win.value(u_best)
    curvature = _curvature_sigma(win.dense, chi, chi_best)
    if win.log:
        curvature *= value
    # the grid's means redrawn within their standard errors, and the whole fit made again
    # (the best grid point, so the window, may change too)
    rng = np.random.default_rng(REDRAW_SEED)
    se = np.sqrt(table.se2)
    redrawn = []
    for _ in range(REDRAWS):
        means = table.mean + rng.standard_normal(se.shape) * se
        other = _Window(table, win.xs, means, log_ok)
        redrawn.append(other.value(other.minimum(means)[0]))
    sigma = math.hypot(curvature, float(np.std(redrawn)))
    return SurfaceFit(value=value, sigma=float(sigma), chi2=chi_best, interval=win.interval)


class _Table:
    """The comparisons' values as arrays, one row per measured line (rows align by line:
    a comparison lists them worst first): the model's mean, its variance over seeds, the
    standard error the point's mean had, and what a row's z needs."""

    def __init__(self, cmps: list[Comparison], full_seeds: dict[str, int]):
        lines = sorted(r.line for r in cmps[0].rows)
        by_line = [{r.line: r for r in c.rows} for c in cmps]
        first = by_line[0]
        shape = (len(lines), len(cmps))
        self.mean, self.var, self.se2 = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.given = np.zeros(shape, dtype=bool)
        self.valid_share = np.ones(shape)
        self.z_node = np.full(shape, MISSING_Z)             # each point's own |z|
        for k, rows in enumerate(by_line):
            for i, line in enumerate(lines):
                r = rows[line]
                if r.z is not None:
                    self.z_node[i, k] = abs(r.z)
                if r.model is None:
                    continue
                self.given[i, k] = True
                self.mean[i, k] = r.model
                spread = r.model_spread if math.isfinite(r.model_spread) else 0.0
                self.var[i, k] = spread ** 2
                self.se2[i, k] = r.model_se ** 2 if math.isfinite(r.model_se) else 0.0
                self.valid_share[i, k] = r.seeds_valid / max(1, r.seeds)
        self.arched = np.array([first[x].quantity == "arched" for x in lines])[:, None]
        self._pool_neighbours(by_line, lines)
        self.measured = np.array([first[x].measured for x in lines])[:, None]
        self.sigma = np.array([first[x].sigma for x in lines])[:, None]
        self.n = [first[x].n for x in lines]
        self.full = np.array([full_seeds.get(first[x].case, first[x].seeds) for x in lines],
                             dtype=float)[:, None]

    def _pool_neighbours(self, by_line: list[dict], lines: list[int]) -> None:
        """Each value's seed variance at a point pooled with its two neighbours' (weighted
        by degrees of freedom). A grid point on two seeds estimates a variance from one
        degree of freedom, so its own would often say a mean is known far better than it is
        (and a point with one valid seed, perfectly): the fit's sigma came out too small.
        The variance changes slowly along the grid, so three points give three to five
        degrees of freedom. Arching's error is binomial, from its share: left alone."""
        valid = np.array([[rows[line].seeds_valid for rows in by_line] for line in lines],
                         dtype=float)
        df = np.where(self.given, np.maximum(valid - 1.0, 0.0), 0.0)
        pooled = self.var.copy()
        for k in range(self.var.shape[1]):
            near = slice(max(k - 1, 0), k + 2)
            weight = df[:, near].sum(axis=1)
            mixed = (df[:, near] * self.var[:, near]).sum(axis=1) / np.maximum(weight, 1.0)
            pooled[:, k] = np.where(weight > 0, mixed, self.var[:, k])
        keep = self.arched[:, 0][:, None] | ~self.given
        self.var = np.where(keep, self.var, pooled)
        self.se2 = np.where(keep, self.se2, self.var / np.maximum(valid, 1.0))

    def z2(self, mean: np.ndarray, var: np.ndarray, node, smooth: np.ndarray) -> np.ndarray:
        """z^2 of every value (values x points) for model means `mean` and seed variances
        `var` at the full seeds, as compare computes it (Welch-Student for a value, the
        binomial standard error with its half-count prior for arching); `node`: the grid
        point (per column) whose own z a value keeps where `smooth` (values,) is False, the
        values some point of the interpolation cannot give."""
        k = np.maximum(1.0, np.round(self.full * self.valid_share[:, node]))
        residual = mean - self.measured
        z = normal_equivalent_z_array(residual, self.sigma[:, 0], self.n, var / k, k)
        share = np.clip(mean, 0.0, 1.0)
        p = (share * k + 0.5) / (k + 1.0)
        arched = (share - self.measured) / np.sqrt(self.sigma ** 2 + p * (1 - p) / k)
        z = np.where(self.arched, arched, z)
        return np.where(smooth[:, None], z ** 2, self.z_node[:, node] ** 2)


class _Window:
    """The three grid points interpolated through, around the best one for node means
    `means`, and the dense coordinates between the best point's neighbours."""

    def __init__(self, table: _Table, xs: list[float], means: np.ndarray, log_ok: bool):
        self.table, self.xs = table, xs
        cols = np.arange(len(xs))
        node_chi = table.z2(means, table.var, cols, np.ones(len(table.n), bool))
        node_chi = np.where(table.given, node_chi, table.z_node ** 2).sum(axis=0)
        i = int(np.argmin(node_chi))
        self.j = j = min(max(i - 1, 0), len(xs) - 3)
        nodes = np.array(xs[j:j + 3])
        self.interval = (xs[max(i - 1, 0)], xs[min(i + 1, len(xs) - 1)])
        self.log = log_ok and nodes[0] > 0
        self.u_nodes = self._u(nodes)
        self.dense = np.linspace(*self._u(np.array(self.interval)), DENSE)
        self.smooth = table.given[:, j:j + 3].all(axis=1)

    def _u(self, x: np.ndarray) -> np.ndarray:
        return np.log(x) if self.log else np.asarray(x, dtype=float)

    def value(self, u: float) -> float:
        """The parameter at coordinate u: the interval's ends exactly, nothing beyond them
        (exp(log(0.1)) is 0.1 and a few ulps: out of a parameter's bounds)."""
        lo, hi = self.interval
        if u <= self.dense[0]:
            return lo
        if u >= self.dense[-1]:
            return hi
        return float(min(max(math.exp(u) if self.log else u, lo), hi))

    def predicted(self, means: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The predicted chi-square at coordinates u for node means `means`."""
        j = self.j
        near = np.abs(u[:, None] - self.u_nodes[None, :]).argmin(axis=1) + j
        mean = PchipInterpolator(self.u_nodes, means[:, j:j + 3], axis=1)(u)
        var = PchipInterpolator(self.u_nodes, self.table.var[:, j:j + 3], axis=1)(u)
        return self.table.z2(mean, var, near, self.smooth).sum(axis=0)

    def minimum(self, means: np.ndarray) -> tuple[float, float, np.ndarray]:
        """(u, chi-square) of the predicted minimum: the dense grid's best point, or the
        vertex of the parabola through it and its neighbours where that is lower; and the
        dense curve."""
        u_all = self.dense
        chi = self.predicted(means, u_all)
        b = int(np.argmin(chi))
        if 0 < b < DENSE - 1:
            (u0, u1, _), (c0, c1, c2) = u_all[b - 1:b + 2], chi[b - 1:b + 2]
            bend = c0 - 2 * c1 + c2
            if bend > 0:
                u = u1 + 0.5 * (u1 - u0) * (c0 - c2) / bend
                at = float(self.predicted(means, np.array([u]))[0])
                if at < chi[b]:
                    return float(u), at, chi
        return float(u_all[b]), float(chi[b]), chi


def _curvature_sigma(u: np.ndarray, chi: np.ndarray, chi_min: float) -> float:
    """One sigma in u: from a parabola through the predicted chi-square within 4 of its
    minimum (two sigma); where that is not convex (a plateau, a kink at a bound), half the
    width of the region within 1 of the minimum, which is what delta chi^2 = 1 means without
    a parabola (at an end of the interval searched it is a lower bound)."""
    close = chi <= chi_min + 4.0
    if np.count_nonzero(close) >= 3 and np.ptp(u[close]) > 0:
        a, _, _ = np.polyfit(u[close], chi[close], 2)
        if a > 0:
            return float(1 / math.sqrt(a))
    within = u[chi <= chi_min + 1.0]
    return float(max(np.ptp(within), u[1] - u[0]) / 2) if within.size else math.nan
