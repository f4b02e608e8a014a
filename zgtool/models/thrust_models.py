"""Candidate curve models of a static rotor test: force (or torque) against servo command.

Every model is a frozen dataclass with ``__call__`` (value), ``deriv`` (d value / d command, per
microsecond), ``n_params`` (for the one-standard-error rule) and ``to_dict``/``model_from_dict``.
The fitters take command ``x`` (us) and value ``y`` and return a fitted model.

Physically shaped models, for symmetric variable-pitch blades at constant rotor speed, in the
scaled pitch coordinate ``u = (x - x0) / s`` (blade pitch is linear in servo command):

* ``bem_odd``: ``c0 + c1 u + c2 u|u| + c3 u^3``. Blade-element theory for an untwisted,
  constant-chord blade in uniform inflow gives the thrust coefficient
  ``C_T = (sigma a / 2) (theta / 3 - lambda / 2)`` and hover momentum theory the inflow ratio
  ``lambda = sqrt(C_T / 2)`` (Leishman, Principles of Helicopter Aerodynamics, 2nd ed., ch. 3
  "Blade Element Analysis" and ch. 2 "Momentum theory"). Eliminating ``lambda`` makes thrust grow
  like ``theta |theta|`` near zero pitch and like ``theta`` at larger pitch; with symmetric blades
  a negative pitch mirrors a positive one, so the curve is odd about the rigging point ``x0``.
  ``c3`` takes the stiffening/softening of the real blade; ``c0`` a load-cell zero offset.
* ``bem_momentum``: ``c0 + c1 u + c2 sign(u) (sqrt(1 + g |u|) - 1)^2``: the closed-form
  solution of the same two equations: ``lambda^2 + (sigma a / 8) lambda - sigma a theta / 12 = 0``
  gives ``lambda = (sigma a / 16) (sqrt(1 + 64 theta / (3 sigma a)) - 1)`` and ``C_T = 2 lambda^2``
  (derived here from the two equations above). ``g`` is the one shape constant
  ``64 / (3 sigma a)`` in scaled pitch units; ``c1`` takes what the ideal theory misses near zero
  pitch (tip loss, non-uniform inflow, blade flexing).
* ``bem_even`` (torque): ``c0 + c2 u^2 + c3 |u|^3 + c4 u^4``. Shaft power is induced plus profile
  power, ``C_P = kappa C_T^{3/2} / sqrt(2) + sigma C_d0 / 8`` (modified momentum theory, Leishman
  ch. 2); with a drag polar ``C_d = C_d0 + d2 alpha^2`` and ``C_T ~ u|u|`` it is even in pitch,
  built from ``u^2, |u|^3, u^4``.

Generic models: polynomials in the scaled command (degree chosen by CV), least-squares cubic
B-splines with uniform interior knots (knot count by CV), and PCHIP (Fritsch and Carlson,
SIAM J. Numer. Anal. 17(2), 1980) through binned means, which is monotone wherever the means are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from zgtool.errors import ZgtoolError

BASIS_KINDS = ("bem_odd", "bem_even", "bem_momentum", "poly")


def _basis(kind: str, u: np.ndarray, g: float, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Design matrix and its derivative with respect to u (columns are the basis functions)."""
    au = np.abs(u)
    if kind == "bem_odd":
        one = np.ones_like(u)
        return (np.stack([one, u, u * au, u ** 3], axis=-1),
                np.stack([0 * u, one, 2 * au, 3 * u * u], axis=-1))
    if kind == "bem_even":
        one = np.ones_like(u)
        return (np.stack([one, u * u, au ** 3, u ** 4], axis=-1),
                np.stack([0 * u, 2 * u, 3 * u * au, 4 * u ** 3], axis=-1))
    if kind == "bem_momentum":
        root = np.sqrt(1.0 + g * au)
        one = np.ones_like(u)
        return (np.stack([one, u, np.sign(u) * (root - 1.0) ** 2], axis=-1),
                np.stack([0 * u, one, g * (1.0 - 1.0 / root)], axis=-1))
    powers = np.arange(degree + 1)
    value = u[..., None] ** powers
    dval = np.zeros_like(value)
    dval[..., 1:] = powers[1:] * u[..., None] ** (powers[1:] - 1)
    return value, dval


@dataclass(frozen=True)
class BasisModel:
    """``y = sum_k coef_k B_k(u)``, ``u = (x - center_us) / scale_us``."""

    kind: str
    center_us: float
    scale_us: float
    coef: tuple[float, ...]
    g: float = 0.0
    degree: int = 0
    nonlinear: int = 0          # fitted nonlinear parameters (x0, g) counted in n_params

    @property
    def name(self) -> str:
        return f"poly{self.degree}" if self.kind == "poly" else self.kind

    @property
    def n_params(self) -> int:
        return len(self.coef) + self.nonlinear

    @cached_property
    def _coef(self) -> np.ndarray:
        return np.asarray(self.coef, dtype=float)

    def __call__(self, x):
        if isinstance(x, float | int):
            return self._scalar((x - self.center_us) / self.scale_us, False)
        u = (np.asarray(x, dtype=float) - self.center_us) / self.scale_us
        value = _basis(self.kind, np.atleast_1d(u), self.g, self.degree)[0] @ self._coef
        return float(value[0]) if np.ndim(x) == 0 else value

    def deriv(self, x):
        if isinstance(x, float | int):
            return self._scalar((x - self.center_us) / self.scale_us, True) / self.scale_us
        u = (np.asarray(x, dtype=float) - self.center_us) / self.scale_us
        value = _basis(self.kind, np.atleast_1d(u), self.g, self.degree)[1] @ self._coef / self.scale_us
        return float(value[0]) if np.ndim(x) == 0 else value

    def _scalar(self, u: float, deriv: bool) -> float:
        """Plain-float evaluation (value, or d/du): a few microseconds, for per-step callers."""
        c, au = self.coef, abs(u)
        if self.kind == "bem_odd":
            return c[1] + 2 * c[2] * au + 3 * c[3] * u * u if deriv else c[0] + u * (c[1] + c[2] * au + c[3] * u * u)
        if self.kind == "bem_even":
            return (2 * c[1] * u + 3 * c[2] * u * au + 4 * c[3] * u ** 3 if deriv
                    else c[0] + u * u * (c[1] + c[2] * au + c[3] * u * u))
        if self.kind == "bem_momentum":
            root = math.sqrt(1.0 + self.g * au)
            if deriv:
                return c[1] + c[2] * self.g * (1.0 - 1.0 / root)
            return c[0] + c[1] * u + math.copysign(c[2] * (root - 1.0) ** 2, u) if u != 0 else c[0]
        if deriv:
            return sum(k * c[k] * u ** (k - 1) for k in range(1, len(c)))
        acc = 0.0
        for ck in reversed(c):                 # Horner
            acc = acc * u + ck
        return acc

    def to_dict(self) -> dict:
        out = {"kind": self.kind, "center_us": self.center_us, "scale_us": self.scale_us,
               "coef": list(self.coef), "nonlinear_params": self.nonlinear}
        if self.kind == "bem_momentum":
            out["g"] = self.g
        if self.kind == "poly":
            out["degree"] = self.degree
        return out


class _ScipyCurve:
    """Evaluation shared by the scipy-backed families: ``_curve`` is the scipy object."""

    @cached_property
    def _dcurve(self):
        return self._curve.derivative()

    def __call__(self, x):
        value = self._curve(np.asarray(x, dtype=float))
        return float(value) if np.ndim(x) == 0 else value

    def deriv(self, x):
        value = self._dcurve(np.asarray(x, dtype=float))
        return float(value) if np.ndim(x) == 0 else value


@dataclass(frozen=True)
class SplineModel(_ScipyCurve):
    """Least-squares cubic B-spline (scipy BSpline with knots ``t`` and coefficients ``c``)."""

    t: tuple[float, ...]
    c: tuple[float, ...]
    k: int = 3

    @property
    def name(self) -> str:
        return f"spline{len(self.t) - 2 * (self.k + 1)}"

    @property
    def n_params(self) -> int:
        return len(self.c)

    @cached_property
    def _curve(self):
        from scipy import interpolate   # scipy loads only for the spline kinds (vehicle load stays light)

        return interpolate.BSpline(np.asarray(self.t), np.asarray(self.c), self.k, extrapolate=True)


    def to_dict(self) -> dict:
        return {"kind": "spline", "t": list(self.t), "c": list(self.c), "k": self.k}


@dataclass(frozen=True)
class PchipModel(_ScipyCurve):
    """PCHIP through the knots ``(x_us, y)`` (binned means of the stand)."""

    x_us: tuple[float, ...]
    y: tuple[float, ...]

    name = "pchip"

    @property
    def n_params(self) -> int:
        return len(self.y)

    @cached_property
    def _curve(self):
        from scipy import interpolate

        return interpolate.PchipInterpolator(np.asarray(self.x_us), np.asarray(self.y), extrapolate=True)


    def to_dict(self) -> dict:
        return {"kind": "pchip", "x_us": list(self.x_us), "y": list(self.y)}


def model_from_dict(d: dict, where: str):
    """Rebuild a model from ``to_dict`` output; ``where`` names the file and key for errors."""
    try:
        kind = d["kind"]
        if kind in BASIS_KINDS:
            return BasisModel(kind, float(d["center_us"]), float(d["scale_us"]),
                              tuple(float(c) for c in d["coef"]), g=float(d.get("g", 0.0)),
                              degree=int(d.get("degree", 0)), nonlinear=int(d.get("nonlinear_params", 0)))
        if kind == "spline":
            return SplineModel(tuple(map(float, d["t"])), tuple(map(float, d["c"])), int(d.get("k", 3)))
        if kind == "pchip":
            return PchipModel(tuple(map(float, d["x_us"])), tuple(map(float, d["y"])))
    except (KeyError, TypeError, ValueError) as exc:
        raise ZgtoolError(f"{where}: malformed model ({type(exc).__name__}: {exc})") from None
    raise ZgtoolError(f"{where}: unknown model kind '{kind}'")


# ----------------------------------------------------------------------------------------- fitting

def _lstsq(A: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = A @ coef - y
    return coef, float(r @ r)


def _lstsq_nonneg(A: np.ndarray, y: np.ndarray, nonneg: tuple[int, ...]) -> tuple[np.ndarray, float]:
    """Least squares with ``coef[j] >= 0`` for j in ``nonneg``, exact for a few constraints.

    By the KKT conditions the constrained optimum is the unconstrained optimum on the columns
    left once its active constraints (coefficients at 0) are dropped, so the best feasible of all
    2^m drop-sets is the optimum (m <= 2 here). The solves use the normal equations of the few
    well-scaled columns (|u| <~ 1.3), which is cheap and accurate enough for a 3-4 column basis.
    """
    if not nonneg:
        return _lstsq(A, y)
    G, b, yy = A.T @ A, A.T @ y, float(y @ y)
    try:
        coef = np.linalg.solve(G, b)
        if np.all(coef[list(nonneg)] >= 0):        # unconstrained optimum is feasible: done
            return coef, float(yy - coef @ b)
    except np.linalg.LinAlgError:
        pass
    best = (None, np.inf)
    for mask in range(1, 2 ** len(nonneg)):
        drop = [j for i, j in enumerate(nonneg) if mask >> i & 1]
        keep = [j for j in range(A.shape[1]) if j not in drop]
        coef = np.zeros(A.shape[1])
        try:
            coef[keep] = np.linalg.solve(G[np.ix_(keep, keep)], b[keep])
        except np.linalg.LinAlgError:
            continue
        sse = yy - 2.0 * coef @ b + coef @ G @ coef
        if all(coef[j] >= 0 for j in nonneg) and sse < best[1]:
            best = (coef, float(sse))
    if best[0] is None:
        raise _Unfittable("singular design matrix")
    return best


#: Thrust rises with pitch: the linear and the u|u| / momentum terms of the physical thrust
#: models are kept >= 0 (the fit is then monotone by construction where c3 allows).
_NONNEG = {"bem_odd": (1, 2), "bem_momentum": (1, 2), "bem_even": ()}


def fit_poly(x, y, degree: int, center: float, scale: float) -> BasisModel:
    A = _basis("poly", (x - center) / scale, 0.0, degree)[0]
    coef, _ = _lstsq(A, y)
    return BasisModel("poly", center, scale, tuple(map(float, coef)), degree=degree)


def _x0_bounds(x: np.ndarray) -> tuple[float, float]:
    """The rigging point is searched in the middle half of the stand range (it is near neutral)."""
    lo, hi = float(x.min()), float(x.max())
    return lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)


def fit_symmetric(x, y, kind: str, scale: float) -> BasisModel:
    """``bem_odd`` / ``bem_even``: variable projection, linear LSQ inside a 1-D search over x0."""

    def sse(x0):
        return _lstsq_nonneg(_basis(kind, (x - x0) / scale, 0.0, 0)[0], y, _NONNEG[kind])[1]

    lo, hi = _x0_bounds(x)
    grid = np.linspace(lo, hi, 41)
    best = grid[int(np.argmin([sse(v) for v in grid]))]
    step = grid[1] - grid[0]
    from scipy import optimize

    res = optimize.minimize_scalar(sse, bounds=(max(lo, best - step), min(hi, best + step)),
                                   method="bounded", options={"xatol": 1e-3})
    x0 = float(res.x)
    coef, _ = _lstsq_nonneg(_basis(kind, (x - x0) / scale, 0.0, 0)[0], y, _NONNEG[kind])
    return BasisModel(kind, x0, scale, tuple(map(float, coef)), nonlinear=1)


def fit_momentum(x, y, scale: float) -> BasisModel:
    """``bem_momentum``: variable projection over (x0, log g), Nelder-Mead from the best grid point."""

    def sse(p):
        x0, lg = p
        A = _basis("bem_momentum", (x - x0) / scale, float(np.exp(lg)), 0)[0]
        return _lstsq_nonneg(A, y, _NONNEG["bem_momentum"])[1]

    lo, hi = _x0_bounds(x)
    starts = [(a, b) for a in np.linspace(lo, hi, 9) for b in np.log([0.3, 3.0, 30.0, 300.0])]
    p0 = min(starts, key=sse)
    # Stop at 1e-3 us in x0 / 1e-3 in log g, or an SSE change of 1e-9 of its start value.
    from scipy import optimize

    res = optimize.minimize(sse, p0, method="Nelder-Mead",
                            options={"xatol": 1e-3, "fatol": 1e-9 * sse(p0), "maxiter": 400})
    x0 = float(np.clip(res.x[0], lo, hi))
    g = float(np.exp(np.clip(res.x[1], np.log(1e-3), np.log(1e5))))
    coef, _ = _lstsq_nonneg(_basis("bem_momentum", (x - x0) / scale, g, 0)[0], y, _NONNEG["bem_momentum"])
    return BasisModel("bem_momentum", x0, scale, tuple(map(float, coef)), g=g, nonlinear=2)


def fit_spline(x, y, n_interior: int) -> SplineModel:
    lo, hi = float(x.min()), float(x.max())
    inner = np.linspace(lo, hi, n_interior + 2)[1:-1]
    t = np.r_[[lo] * 4, inner, [hi] * 4]
    order = np.argsort(x, kind="stable")
    try:
        from scipy import interpolate

        spl = interpolate.make_lsq_spline(x[order], y[order], t, k=3)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise _Unfittable(str(exc)) from None
    return SplineModel(tuple(t), tuple(spl.c), 3)


def fit_pchip(x, y, n_bins: int | None) -> PchipModel:
    """PCHIP of means per command level (``n_bins`` None) or per equal-width bin."""
    if n_bins is None:
        knots, inv = np.unique(x, return_inverse=True)
    else:
        edges = np.linspace(x.min(), x.max(), n_bins + 1)
        inv = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_bins - 1)
        used = np.unique(inv)
        inv = np.searchsorted(used, inv)
        knots = np.bincount(inv, weights=x) / np.bincount(inv)
    means = np.bincount(inv, weights=y) / np.bincount(inv)
    if len(knots) < 2:
        raise _Unfittable("fewer than two command levels")
    return PchipModel(tuple(knots), tuple(means))


class _Unfittable(Exception):
    """A candidate that cannot be fitted on this (training) set; it is skipped, not an error."""
