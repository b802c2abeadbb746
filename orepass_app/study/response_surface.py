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
scatter of the minimum when the grid's means are redrawn within their standard errors
(a parametric bootstrap, from a seeded generator), added in quadrature: a grid on two seeds
places the minimum less well than the data alone would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .compare import Comparison, normal_equivalent_z_array
from .objective import MISSING_Z

DENSE = 121             # points the predicted chi-square is evaluated at, between the ends
REDRAWS = 100           # bootstrap redraws of the grid's means
REDRAW_SEED = 20261218  # the bootstrap's generator: the same grid, the same uncertainty


@dataclass
class SurfaceFit:
    value: float            # the parameter at the predicted minimum
    sigma: float            # one sigma (nan where the predicted chi-square is flat)
    chi2: float             # the predicted chi-square there, at the full seeds
    interval: tuple[float, float]   # where the minimum was looked for


def surface_fit(xs: list[float], cmps: list[Comparison], full_seeds: dict[str, int],
                log_ok: bool) -> SurfaceFit:
    """The minimum of the chi-square predicted from comparisons `cmps` at parameter values
    `xs` (ascending, at least three), for an ensemble of `full_seeds[case]` seeds per case.
    `log_ok`: the parameter acts over decades, so interpolate in log where all three points
    are positive."""
    if len(xs) < 3 or len(xs) != len(cmps) or list(xs) != sorted(xs):
        raise ValueError("surface_fit needs three or more ascending points, one comparison each")
    table = _Table(cmps, full_seeds)
    node_chi = [float(np.sum(table.z2(table.mean[:, k], table.var[:, k], k)))
                for k in range(len(xs))]
    i = int(np.argmin(node_chi))
    j = min(max(i - 1, 0), len(xs) - 3)          # the three points interpolated through
    nodes = np.array(xs[j:j + 3], dtype=float)
    lo, hi = xs[max(i - 1, 0)], xs[min(i + 1, len(xs) - 1)]
    log = log_ok and nodes[0] > 0
    g = np.log if log else (lambda v: np.asarray(v, dtype=float))
    u_nodes = g(nodes)
    dense_u = np.linspace(float(g(lo)), float(g(hi)), DENSE)
    weights = _lagrange(u_nodes, dense_u)                       # (DENSE, 3)
    near = np.abs(dense_u[:, None] - u_nodes[None, :]).argmin(axis=1) + j

    def predicted(means: np.ndarray, u: np.ndarray = dense_u) -> np.ndarray:
        """Predicted chi-square at coordinates u for node means (values x 3)."""
        w = weights if u is dense_u else _lagrange(u_nodes, u)
        mean = means @ w.T                                      # (values, len(u))
        var = np.clip(table.var[:, j:j + 3] @ w.T, 0.0, None)
        nearest = near if u is dense_u else \
            np.abs(u[:, None] - u_nodes[None, :]).argmin(axis=1) + j
        return table.z2(mean, var, nearest).sum(axis=0)

    def minimum(means: np.ndarray) -> tuple[float, float, np.ndarray]:
        """(u, chi-square) of the predicted minimum: the dense grid's best point, or the
        vertex of the parabola through it and its neighbours where that is lower; and the
        dense curve."""
        chi = predicted(means)
        b = int(np.argmin(chi))
        if 0 < b < DENSE - 1:
            (u0, u1, u2), (c0, c1, c2) = dense_u[b - 1:b + 2], chi[b - 1:b + 2]
            bend = c0 - 2 * c1 + c2
            if bend > 0:
                u = u1 + 0.5 * (u1 - u0) * (c0 - c2) / bend
                at = float(predicted(means, np.array([u]))[0])
                if at < chi[b]:
                    return float(u), at, chi
        return float(dense_u[b]), float(chi[b]), chi

    means = table.mean[:, j:j + 3]
    u_best, chi_best, chi = minimum(means)
    value = float(np.exp(u_best) if log else u_best)
    curvature = _curvature_sigma(dense_u, chi, chi_best)
    rng = np.random.default_rng(REDRAW_SEED)
    se = np.sqrt(table.se2[:, j:j + 3])
    redrawn = [minimum(means + rng.standard_normal(se.shape) * se)[0] for _ in range(REDRAWS)]
    spread = float(np.std(redrawn))
    sigma_u = math.hypot(curvature, spread) if math.isfinite(curvature) else math.nan
    sigma = value * sigma_u if log else sigma_u
    return SurfaceFit(value=value, sigma=float(sigma), chi2=chi_best,
                      interval=(float(lo), float(hi)))


class _Table:
    """The comparisons' values as arrays, one row per measured line: the model's mean, its
    variance over seeds, the standard error the grid's mean had, and what a row's z needs."""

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
        self.measured = np.array([first[x].measured for x in lines])
        self.sigma = np.array([first[x].sigma for x in lines])
        self.n = [first[x].n for x in lines]
        self.arched = np.array([first[x].quantity == "arched" for x in lines])
        self.full = np.array([full_seeds.get(first[x].case, first[x].seeds) for x in lines],
                             dtype=float)
        # a value some point cannot give is not interpolated: it keeps the nearest point's z
        self.smooth = self.given.all(axis=1)

    def z2(self, mean: np.ndarray, var: np.ndarray, node) -> np.ndarray:
        """z^2 of every value for model means `mean` and seed variances `var` (values, ...)
        at the full seeds; `node`: the grid point (or, per column, the nearest one) whose own
        z a value that cannot be interpolated keeps."""
        share = self.valid_share[:, node]
        k = np.maximum(1.0, np.round(self.full.reshape(-1, *[1] * (mean.ndim - 1)) * share))
        se2 = var / k
        sigma = self.sigma.reshape(-1, *[1] * (mean.ndim - 1))
        residual = mean - self.measured.reshape(sigma.shape)
        z = normal_equivalent_z_array(residual, sigma, self.n, se2, k)
        plain = residual / np.sqrt(sigma ** 2 + se2)
        arched = self.arched.reshape(sigma.shape)
        z = np.where(arched, plain, z)
        kept = self.z_node[:, node]
        smooth = self.smooth.reshape(sigma.shape)
        return np.where(smooth, z ** 2, kept ** 2)


def _lagrange(nodes: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Weights of the quadratic through three nodes at each u: value(u) = weights @ values."""
    a, b, c = nodes
    return np.stack([(u - b) * (u - c) / ((a - b) * (a - c)),
                     (u - a) * (u - c) / ((b - a) * (b - c)),
                     (u - a) * (u - b) / ((c - a) * (c - b))], axis=1)


def _curvature_sigma(u: np.ndarray, chi: np.ndarray, chi_min: float) -> float:
    """One sigma in u from a parabola through the predicted chi-square within 4 of its
    minimum (two sigma); nan where that is flat or not convex."""
    close = chi <= chi_min + 4.0
    if np.count_nonzero(close) < 3 or np.ptp(u[close]) == 0:
        return math.nan
    a, _, _ = np.polyfit(u[close], chi[close], 2)
    return float(1 / math.sqrt(a)) if a > 0 else math.nan
