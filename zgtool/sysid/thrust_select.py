"""Choosing the curve model: grouped K-fold cross-validation and the one-standard-error rule.

Folds hold out whole command levels (every point measured at that command, up and down passes
alike): holding out single points would leave the twin point of the other pass in the training
set and let an interpolant score its noise as skill. Levels are interleaved over the folds (level
i goes to fold i mod K) so each fold samples the whole range; the lowest and highest levels are
always trained on, because candidates are compared as interpolants and the curve is never used
outside the stand's range. Within a family the hyper-parameter (degree, knots, bins) and then the
family are chosen by the one-standard-error rule: the simplest candidate whose CV error is within
one standard error of the best (Hastie, Tibshirani and Friedman, The Elements of Statistical
Learning, 2nd ed., section 7.10). Hyper-parameters use the same folds (no nested CV), which
flatters flexible families slightly; the rule's bias toward simplicity counters that.

Two guards for short stands (issue: 11-point RCbenchmark files chose a 7-parameter poly6 74 times
out of 208 and lost range to its end wiggles):

* Complexity is bounded by the data: a candidate with more parameters than half the distinct
  commands is admitted only when its CV RMSE is at most FLEX_MARGIN (half) of the best physical
  model's (blade-element families), i.e. when the data plainly hold more shape than physics gives.
  PCHIP is exempt: it is shape-preserving (monotone wherever the level means are; Fritsch and
  Carlson, SIAM J. Numer. Anal. 17(2), 1980), so it cannot wiggle between points, and its CV
  error already charges it for interpolating noise.
* Where the measured thrust rises to an end of the stand's range (the mean at the lowest command
  is below the next level's; the highest mean is at the highest command, or the peak's command),
  the chosen curve's invertible range should reach it. If the one-SE choice stops short by more
  than END_TOLERANCE of a level spacing, the admitted candidate with the lowest CV error among
  those that reach the ends replaces it, provided its CV RMSE exceeds the one-SE choice's by at
  most END_SPAN_SHARE (2.5 %) of the measured thrust range: a few hundredths of a newton of fit
  bought with tens of microseconds of unusable command at full thrust is a bad trade for the
  controller. Otherwise the one-SE choice stands (each score in the JSON carries its
  ``admitted`` flag and ``end_shortfall_us``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from zgtool.errors import ZgtoolError
from zgtool.models import thrust_models as tm
from zgtool.models.thrust_curve import invertible_range

FOLDS = 5
#: Bumped whenever the choice rules change, so cached stand fits (keyed by it) are redone.
SELECTION_VERSION = 2
MAX_POLY_DEGREE = 9
MAX_SPLINE_KNOTS = 10
#: Above this many distinct commands, PCHIP knots are means over equal-width bins.
PCHIP_MAX_LEVELS = 60
#: Families built from blade-element/momentum physics (thrust_models).
PHYSICAL = ("bem_odd", "bem_momentum", "bem_even")
#: A candidate with more parameters than half the distinct commands needs a CV RMSE at most this
#: share of the best physical model's.
FLEX_MARGIN = 0.5
#: A curve "reaches" an end when it stops short of it by at most this share of a level spacing ...
END_TOLERANCE = 0.05
#: ... and one that does may replace the one-SE choice at a CV RMSE cost of this share of the thrust range.
END_SPAN_SHARE = 0.025
#: Families exempt from the complexity bound (see the module docstring).
SHAPE_PRESERVING = ("pchip",)


@dataclass(frozen=True)
class Candidate:
    family: str
    name: str
    fit: Callable[[np.ndarray, np.ndarray], object]


@dataclass(frozen=True)
class Selection:
    model: object
    scores: tuple[dict, ...]      # every candidate: family, name, cv_rmse, cv_se, n_params, chosen

    def table(self) -> list[dict]:
        return [dict(s) for s in self.scores]


def _levels(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct commands (to 1e-6 us, so float noise does not split a level) and each point's level."""
    return np.unique(np.round(x, 6), return_inverse=True)


def fold_ids(x: np.ndarray, k: int) -> np.ndarray:
    """Fold of every point (-1: always in training): interleaved over the sorted command levels."""
    levels, inv = _levels(x)
    fold_of_level = np.arange(levels.size) % k
    fold_of_level[[0, -1]] = -1
    return fold_of_level[inv]


def candidates(kind: str, x: np.ndarray, k: int = FOLDS) -> list[Candidate]:
    """The candidate models for ``kind`` "thrust" (odd physics) or "torque" (even physics)."""
    center = float(0.5 * (x.min() + x.max()))
    scale = float(0.5 * (x.max() - x.min()))
    n_levels = _levels(x)[0].size
    out = []
    if kind == "thrust":
        out.append(Candidate("bem_odd", "bem_odd", lambda a, b: tm.fit_symmetric(a, b, "bem_odd", scale)))
        out.append(Candidate("bem_momentum", "bem_momentum", lambda a, b: tm.fit_momentum(a, b, scale)))
    else:
        out.append(Candidate("bem_even", "bem_even", lambda a, b: tm.fit_symmetric(a, b, "bem_even", scale)))
    # Every fit keeps at least two residual degrees of freedom on the smallest training fold
    # (interior levels are spread over K folds; the two end levels always train).
    max_params = n_levels - int(np.ceil((n_levels - 2) / k)) - 2
    for d in range(1, min(MAX_POLY_DEGREE, max_params - 1) + 1):
        out.append(Candidate("poly", f"poly{d}", lambda a, b, d=d: tm.fit_poly(a, b, d, center, scale)))
    for m in range(1, min(MAX_SPLINE_KNOTS, max_params - 4, (n_levels - 4) // 3) + 1):
        out.append(Candidate("spline", f"spline{m}", lambda a, b, m=m: tm.fit_spline(a, b, m)))
    if n_levels <= PCHIP_MAX_LEVELS:
        out.append(Candidate("pchip", "pchip", lambda a, b: tm.fit_pchip(a, b, None)))
    else:
        for nb in (15, 30, 60):
            out.append(Candidate("pchip", f"pchip{nb}", lambda a, b, nb=nb: tm.fit_pchip(a, b, nb)))
    return out


def cv_score(cand: Candidate, x: np.ndarray, y: np.ndarray, folds: np.ndarray, k: int):
    """Pooled CV mean squared error, its standard error over folds, and the full-data fit."""
    sq = np.full(x.size, np.nan)
    fold_mse = []
    for f in range(k):
        test = folds == f
        if not test.any():
            continue
        try:
            model = cand.fit(x[~test], y[~test])
        except tm._Unfittable:
            return np.inf, np.inf, None
        r = model(x[test]) - y[test]
        sq[test] = r * r
        fold_mse.append(float(np.mean(r * r)))
    try:
        full = cand.fit(x, y)
    except tm._Unfittable:
        return np.inf, np.inf, None
    mse = float(np.nanmean(sq))
    se = float(np.std(fold_mse, ddof=1) / np.sqrt(len(fold_mse))) if len(fold_mse) > 1 else 0.0
    return mse, se, full


def _one_se(rows: list[dict]) -> dict:
    ok = [r for r in rows if np.isfinite(r["_mse"])]
    best = min(ok, key=lambda r: r["_mse"])
    within = [r for r in ok if r["_mse"] <= best["_mse"] + best["_se"]]
    return min(within, key=lambda r: (r["n_params"], r["_mse"]))


def _admissible(rows: list[dict], n_levels: int) -> list[dict]:
    """Candidates within the complexity bound, or beating physics by FLEX_MARGIN (docstring)."""
    physical = [r["_mse"] for r in rows if r["family"] in PHYSICAL and np.isfinite(r["_mse"])]
    bar = FLEX_MARGIN ** 2 * min(physical) if physical else np.inf     # MSE, so the margin squared
    out = []
    for r in rows:
        simple = r["n_params"] <= n_levels // 2 or r["family"] in SHAPE_PRESERVING
        r["admitted"] = bool(np.isfinite(r["_mse"]) and (simple or r["_mse"] <= bar))
        if r["admitted"]:
            out.append(r)
    return out or [r for r in rows if np.isfinite(r["_mse"])]


def rising_ends(x: np.ndarray, y: np.ndarray) -> tuple[float | None, float, float]:
    """Where the measured thrust rises to: (lowest command if it rises from there, else None;
    the command of the highest level mean; the median spacing of the levels)."""
    levels, inv = _levels(x)
    means = np.bincount(inv, weights=y) / np.bincount(inv)
    bottom = float(levels[0]) if means[1] > means[0] else None
    return bottom, float(levels[int(np.argmax(means))]), float(np.median(np.diff(levels)))


def end_shortfall_us(model, x: np.ndarray, y: np.ndarray) -> float:
    """How far (us) the model's invertible range stops short of the ends the data rise to."""
    bottom, peak, _ = rising_ends(x, y)
    rmse = float(np.sqrt(np.mean((model(x) - y) ** 2)))
    try:
        lo, hi = invertible_range(model, (float(x.min()), float(x.max())), rmse)
    except ZgtoolError:
        return float(np.ptp(x))
    return max(0.0, peak - hi) + (0.0 if bottom is None else max(0.0, lo - bottom))


def _reach_the_ends(chosen: dict, admitted: list[dict], x: np.ndarray, y: np.ndarray) -> dict:
    """The END_* rule of the module docstring."""
    tolerance = END_TOLERANCE * rising_ends(x, y)[2]
    for r in admitted:
        r["end_shortfall_us"] = end_shortfall_us(r["_model"], x, y)
    if chosen["end_shortfall_us"] <= tolerance:
        return chosen
    bar = np.sqrt(chosen["_mse"]) + END_SPAN_SHARE * float(np.ptp(y))
    reach = [r for r in admitted if r["end_shortfall_us"] <= tolerance and np.sqrt(r["_mse"]) <= bar]
    return min(reach, key=lambda r: (r["_mse"], r["n_params"])) if reach else chosen


def select_model(x: np.ndarray, y: np.ndarray, kind: str, k: int = FOLDS, source: str = "<arrays>") -> Selection:
    """Score every candidate by grouped K-fold CV; return the one-SE choice fitted to all data."""
    n_levels = _levels(x)[0].size
    if n_levels < k + 3:
        raise ZgtoolError(f"{source}: {n_levels} distinct commands; the {kind} fit needs at least {k + 3} "
                          f"(K = {k} cross-validation folds plus the two ends)")
    folds = fold_ids(x, k)
    rows = []
    for cand in candidates(kind, x, k):
        mse, se, model = cv_score(cand, x, y, folds, k)
        n_params = model.n_params if model is not None else 0
        rows.append({"family": cand.family, "name": cand.name, "_mse": mse, "_se": se,
                     "n_params": n_params, "_model": model})
    if not any(np.isfinite(r["_mse"]) for r in rows):
        raise ZgtoolError(f"{source}: no candidate {kind} model could be fitted")
    admitted = _admissible(rows, n_levels)
    family_best = []
    for fam in dict.fromkeys(r["family"] for r in admitted):
        family_best.append(_one_se([r for r in admitted if r["family"] == fam]))
    chosen = _one_se(family_best)
    if kind == "thrust":
        chosen = _reach_the_ends(chosen, admitted, x, y)
    scores = tuple({"family": r["family"], "name": r["name"],
                    "cv_rmse": float(np.sqrt(r["_mse"])) if np.isfinite(r["_mse"]) else None,
                    "cv_mse_se": r["_se"] if np.isfinite(r["_se"]) else None, "n_params": r["n_params"],
                    "admitted": r.get("admitted", False), "end_shortfall_us": r.get("end_shortfall_us"),
                    "family_choice": any(r is f for f in family_best), "chosen": r is chosen} for r in rows)
    return Selection(chosen["_model"], scores)
