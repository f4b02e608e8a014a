"""Fit every candidate effect to the force-replay residual and pick the one the data support.

Each candidate's 1-3 parameters are fitted by bounded non-linear least squares (trust-region
reflective, scipy ``least_squares``) on the residual channels weighted by their noise floors,
from the best of a few starting points. Candidates are scored with the Bayesian information
criterion with a Gaussian likelihood whose variance is profiled out per channel (Schwarz 1978;
Burnham & Anderson, Model Selection and Multimodel Inference, 2nd ed., eq. 6.2:
BIC = N ln(SSR/N) + k ln N), where N is replaced per channel by the effective sample size of an
AR(1) series, N_eff = N (1 - rho)/(1 + rho), rho the lag-1 autocorrelation of the residual
(Wilks, Statistical Methods in the Atmospheric Sciences, 3rd ed., eq. 5.12): the low-passed
residual samples are far from independent, and counting them as such would make any wiggle
"significant". The effect named is the candidate with the largest BIC drop against the model
as given, provided the drop clears ``DETECTION_DELTA_BIC``; otherwise ``"none"``.

Several effects are found in turn (forward stepwise selection; Burnham & Anderson sec. 3.4 on
its limits): the winner, with its fitted parameters, is added to the model (the vehicle's
``[effects]``), the log is replayed again and the remaining candidates are ranked on the new
residual; this repeats while the best clears the threshold, at most ``MAX_EFFECTS`` times.

The gap is shown two ways: the force-replay gap (``gap``, noise-floor units) and the
trajectory-replay gap: short open-loop simulations re-initialised from the logged state
(``zgtool.diagnosis.replay.trajectory_replay``), RMS of the NED velocity error at the window ends
(m/s), with the model before and after the found effects.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from zgtool.diagnosis.candidates import CANDIDATES, Candidate, Context, Prediction, joint
from zgtool.diagnosis.replay import WINDOW_S, prepare, trajectory_replay, vehicle_plant
from zgtool.errors import ZgtoolError

#: BIC drop a candidate must clear to be named. Kass & Raftery (JASA 90(430), 1995, sec. 3.2)
#: call a drop above 10 "very strong" evidence. Calibrated on simulated flights of the reference
#: vehicle with no hidden effect (benchmarks/bench_diagnose.py --seeds 6, seeds 100-105): the largest
#: drop any candidate reached was -0.3 with servo read-back and 20.1 without (the servo model then
#: carries the force model's floor into the lag/delay fits; 16.9 with the earlier 0.3 m ground
#: exclusion), so the margin without read-back is thin. The smallest drop of a true effect in the
#: benchmark is 53 (ground_effect 1.0 in a 0.6 m hover), then 66 (accel_bias 0.25 m/s^2). The
#: threshold sits between the two, near their geometric mean (sqrt(20 x 53) = 33).
DETECTION_DELTA_BIC = 35.0
#: The model's known uncertainty: the equation-error RMS per channel on simulated flights with
#: no hidden effect (measured 0.005/0.005/0.023-0.028 m/s^2 accelerometer x/y/z, 0.046-0.062 m/s^2
#: kinematic, two seeds), rounded up; servo: the model's position error with the read-back noise
#: averaged out. Its worst case for a parameter -- an error of that RMS shaped like the
#: parameter's own signature -- is added to the parameter's interval, on top of the noise.
MODEL_FLOOR = {"acc": 0.03, "kin": 0.07, "servo": 0.05}
#: Effects found in turn at most (each one re-runs the whole ranking).
MAX_EFFECTS = 3
#: Confidence level of the parameter intervals: +-1.96 sigma, normal approximation.
Z95 = 1.959964


def residuals(ctx: Context, pred: Prediction) -> dict[str, np.ndarray]:
    """Measured minus model, per channel, on the samples the comparison uses."""
    d = ctx.data
    out = {}
    for i, a in enumerate("xyz"):
        out[f"acc_{a}"] = (d.acc_meas[:, i] - pred.acc[:, i])[d.use]
        out[f"kin_{a}"] = (d.kin_sf[:, i] - pred.kin[:, i])[d.use]
    if pred.servo is not None:
        for i in range(4):
            out[f"servo_{i + 1}"] = (d.servo_pos_us[:, i] - pred.servo[:, i])[d.use_full]
    return out


def noise_floor(res: dict[str, np.ndarray]) -> dict[str, float]:
    """Noise level of each channel from its sample-to-sample differences: slow systematic
    disagreement cancels there, noise does not. MAD-based (median |diff| / 0.6745 / sqrt 2;
    Hampel 1974 for the MAD's consistency constant), so a few transients do not inflate it."""
    out = {}
    for name, r in res.items():
        s = float(np.median(np.abs(np.diff(r)))) / (0.6745 * math.sqrt(2.0))
        out[name] = max(s, 1e-9)
    return out


def lag1(r: np.ndarray) -> float:
    r = r - r.mean()
    den = float(r @ r)
    return float(r[1:] @ r[:-1]) / den if den > 0 else 0.0


def effective_n(r: np.ndarray) -> float:
    """N_eff = N (1 - rho)/(1 + rho) (Wilks eq. 5.12), rho clipped to [0, 0.99]."""
    rho = min(max(lag1(r), 0.0), 0.99)
    return r.size * (1.0 - rho) / (1.0 + rho)


def gap(res: dict[str, np.ndarray], floor: dict[str, float]) -> float:
    """Model-data gap: RMS over channels of the residual RMS in units of its noise floor
    (about 1 for a model that explains everything but the noise)."""
    return float(math.sqrt(np.mean([np.mean(r * r) / floor[n] ** 2 for n, r in res.items()])))


def rms(res: dict[str, np.ndarray]) -> dict[str, float]:
    return {n: float(np.sqrt(np.mean(r * r))) for n, r in res.items()}


@dataclass
class CandidateFit:
    name: str
    theta: np.ndarray
    sigma: np.ndarray
    res: dict[str, np.ndarray]
    cost: float
    k: int
    units: tuple[str, ...]
    names: tuple[str, ...]
    delta_bic: float = 0.0
    bic: float = 0.0

    bounds: tuple[tuple[float, float], ...] = ()

    def parameters(self) -> dict:
        """Value, unit and 95 % interval (clipped to the physical bounds; the whole bound range
        when the data do not constrain the parameter at all)."""
        out = {}
        for n, v, s, u, (lo, hi) in zip(self.names, self.theta, self.sigma, self.units, self.bounds):
            a, b = (lo, hi) if not np.isfinite(s) else (max(lo, v - Z95 * s), min(hi, v + Z95 * s))
            out[n] = {"value": float(v), "unit": u, "interval": [float(a), float(b)],
                      "std": float(s) if np.isfinite(s) else None, "identified": bool(np.isfinite(s))}
        return out


def _weighted(ctx, cand, floor, lo, span):
    def fun(z):
        res = residuals(ctx, cand.predict(ctx, lo + span * z))
        return np.concatenate([res[n] / floor[n] for n in floor if n in res])
    return fun


def _systematic(jac: np.ndarray, res: dict[str, np.ndarray], floor: dict[str, float]) -> np.ndarray:
    """Parameter shift (normalised units) that a MODEL_FLOOR-sized error shaped like each
    parameter's own column of J causes, per channel, added in quadrature over channels and
    parameters (linearised least squares: delta = J^+ e)."""
    total = np.zeros(jac.shape[1])
    row = 0
    for name in (n for n in floor if n in res):
        rows = slice(row, row + res[name].size)
        row += res[name].size
        for j in range(jac.shape[1]):
            col = jac[rows, j]
            size = float(np.sqrt(np.mean(col * col)))
            if size == 0.0:
                continue
            e = np.zeros(jac.shape[0])
            e[rows] = col / size * MODEL_FLOOR[name.split("_")[0]] / floor[name]
            total += np.linalg.lstsq(jac, e, rcond=None)[0] ** 2
    return np.sqrt(total)


def fit_candidate(ctx: Context, cand: Candidate, floor: dict[str, float]) -> CandidateFit:
    """Least-squares fit of one candidate's parameters (normalised to [0, 1] inside the bounds)."""
    lo = np.array([p.lo for p in cand.parameters])
    span = np.array([p.hi - p.lo for p in cand.parameters])
    fun = _weighted(ctx, cand, floor, lo, span)
    starts = [np.clip((np.array(g) - lo) / span, 0.0, 1.0) for g in itertools.product(*(p.grid for p in cand.parameters))]
    z0 = min(starts, key=lambda z: float(np.sum(fun(z) ** 2)))
    sol = least_squares(fun, z0, bounds=(0.0, 1.0), diff_step=1e-4, max_nfev=1 if cand.linear else 40,
                        method="trf", x_scale=1.0)
    if cand.linear:   # affine prediction: one Gauss-Newton step from any point is the optimum
        step = np.linalg.lstsq(sol.jac, -sol.fun, rcond=None)[0]
        z = np.clip(z0 + step, 0.0, 1.0)
        sol = least_squares(fun, z, bounds=(0.0, 1.0), diff_step=1e-4, max_nfev=1)
    theta = lo + span * sol.x
    res = residuals(ctx, cand.predict(ctx, theta))
    m = sol.fun.size
    k = len(cand.parameters)
    n_eff = sum(effective_n(res[n]) for n in res)
    # Gauss-Newton covariance, residual variance from the fit, inflated by N / N_eff for the
    # correlated samples (the same AR(1) argument as the score).
    s2 = float(sol.fun @ sol.fun) / max(m - k, 1) * (m / max(n_eff, 1.0))
    cov = np.linalg.pinv(sol.jac.T @ sol.jac) * s2
    sigma2 = np.clip(np.diag(cov), 0.0, None) + _systematic(sol.jac, res, floor) ** 2
    sigma = np.sqrt(sigma2) * span
    # A parameter the residual does not move at all (e.g. the vortex-ring loss in a flight that
    # never descends near v_h under thrust) is unidentified, not known exactly.
    col = np.linalg.norm(sol.jac, axis=0)
    sigma[col <= 1e-9 * max(float(col.max()), 1e-300)] = np.inf
    return CandidateFit(cand.name, theta, sigma, res, float(sol.fun @ sol.fun), k,
                        tuple(p.unit for p in cand.parameters), tuple(p.name for p in cand.parameters),
                        bounds=tuple((p.lo, p.hi) for p in cand.parameters))


def score(fits: list[CandidateFit], base: dict[str, np.ndarray], base_k: int = 0) -> None:
    """BIC per candidate with per-channel N_eff from the best-fitting candidate's residuals;
    ``base_k`` parameters are already in the model the drop is measured against."""
    best = min(fits, key=lambda f: f.cost)
    n_eff = {n: effective_n(r) for n, r in best.res.items()}
    total = sum(n_eff.values())

    def bic(res, k):
        return sum(n_eff[n] * math.log(max(float(np.mean(r * r)), 1e-300)) for n, r in res.items()) + k * math.log(total)

    b0 = bic(base, base_k)
    for f in fits:
        f.bic = bic(f.res, f.k)
        f.delta_bic = b0 - f.bic


@dataclass(frozen=True)
class DiagnoseResult:
    effect: str                 # the first (strongest) effect found, or "none"
    parameters: dict            # its parameters
    gap_before: float
    gap_after: float            # with every effect found added to the model
    ranking: tuple[dict, ...]   # the first round: every candidate against the model as given
    threshold_delta_bic: float
    rms_before: dict
    rms_after: dict
    noise_floor: dict
    disagreement: dict          # phase -> channel -> residual RMS / noise floor, model as given
    fit_log: str
    gap_log: str
    held_out: bool = False      # gap measured on a second log, not the one fitted
    effects: tuple[dict, ...] = ()          # effects found, in turn (strongest first), final joint fit
    steps: tuple[dict, ...] = ()            # each round: the effect added, its fit and the gaps after it
    stopped: dict = field(default_factory=dict)   # why the search ended
    gap_before_trajectory: float | None = None    # m/s, trajectory replay, model as given
    gap_after_trajectory: float | None = None     # m/s, with every effect found
    extra: dict = field(default_factory=dict)
    series: dict = field(default_factory=dict, repr=False, compare=False)   # residual arrays, for figures

    def to_dict(self) -> dict:
        return {"effect": self.effect, "parameters": self.parameters, "gap_before": self.gap_before,
                "gap_after": self.gap_after, "ranking": list(self.ranking), "effects": list(self.effects),
                "steps": list(self.steps),
                "stopped": self.stopped, "threshold_delta_bic": self.threshold_delta_bic, "gap_definition":
                    "RMS over channels of residual RMS / channel noise floor (1 = noise only); gap_after "
                    "with every effect in 'effects' added to the model",
                "gap_before_trajectory": self.gap_before_trajectory,
                "gap_after_trajectory": self.gap_after_trajectory,
                "gap_trajectory_definition": f"RMS over open-loop windows ({WINDOW_S:g} s, each re-initialised "
                                             "from the logged state) of the NED velocity error at the window "
                                             "end, m/s",
                "rms_before": self.rms_before, "rms_after": self.rms_after, "noise_floor": self.noise_floor,
                "disagreement": self.disagreement, "fit_log": self.fit_log, "gap_log": self.gap_log,
                "held_out": self.held_out, **self.extra}

    def to_pandas(self) -> pd.DataFrame:
        return pd.DataFrame([{"effect": r["effect"], "delta_bic": r["delta_bic"], "score": r["score"],
                              **{k: v["value"] for k, v in r["parameters"].items()}} for r in self.ranking])

    def effects_table(self) -> dict:
        """``{effect: {param: value}}`` for a vehicle file's [effects]: every effect found, with
        the values the model used (empty for "none")."""
        return {step["effect"]: dict(step["model_values"]) for step in self.effects}


def with_effect(vehicle, name: str, values: dict):
    """The vehicle with one more effect in its [effects]. Every candidate sets its effect's
    parameters outright, except accel_bias, which is fitted on top of the model's bias."""
    effects = {k: dict(v) for k, v in vehicle.effects.items()}
    if name == "accel_bias":
        old = effects.get(name, {})
        values = {k: float(old.get(k, 0.0)) + float(v) for k, v in values.items()}
    effects[name] = {k: float(v) for k, v in values.items()}
    return dataclasses.replace(vehicle, effects=effects)


def trajectory_gap(data, vehicle) -> float | None:
    """RMS (m/s) over the open-loop windows of the NED velocity error at the window ends, the
    plant and servo chain of ``vehicle`` (its [effects] included) driven by the logged commands."""
    err = trajectory_replay(data, vehicle_plant(vehicle), vehicle)["vel_error_ned_mps"]
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1)))) if err.size else None


def disagreement(ctx: Context, base: dict[str, np.ndarray], floor: dict[str, float]) -> dict:
    """Where the model as given disagrees: residual RMS / noise floor per phase and channel."""
    d = ctx.data
    modes = {"dec": d.mode[d.use], "full": None}
    out = {}
    for phase in dict.fromkeys(modes["dec"]):
        row = {}
        for n, r in base.items():
            if n.startswith("servo"):
                continue
            sel = modes["dec"] == phase
            if sel.sum() >= 3:
                row[n] = float(np.sqrt(np.mean(r[sel] ** 2)) / floor[n])
        out[str(phase) or "all"] = row
    return out


class Diagnoser:
    """``Diagnoser(vehicle).fit(logs)``: name, fit and check the model's missing effect(s).

    Fitted on the first log; with more logs the gap before/after is measured on the second
    (held out), with the parameters fixed. Effects are found in turn (module docstring)."""

    def __init__(self, vehicle, threshold_delta_bic: float = DETECTION_DELTA_BIC, candidates=CANDIDATES,
                 cutoff_hz: float = 2.0, max_effects: int = MAX_EFFECTS):
        self.vehicle = vehicle
        self.threshold = threshold_delta_bic
        self.candidates = tuple(candidates)
        self.cutoff_hz = cutoff_hz
        self.max_effects = max_effects

    def _rank(self, ctx: Context, found, floor, base, base_k) -> list[CandidateFit]:
        taken = {c.name for c, _ in found}
        fits = [fit_candidate(ctx, joint(found, c), floor) for c in self.candidates if c.name not in taken]
        if fits:
            score(fits, base, base_k)
        return sorted(fits, key=lambda f: -f.delta_bic)

    def _search(self, ctx: Context, floor, base) -> tuple[list, list, dict]:
        """Effects in turn: each round refits the found ones together with every remaining
        candidate (``candidates.joint``) and keeps the best if it clears the threshold."""
        found, rounds, k = [], [], 0
        while len(found) < self.max_effects:
            fits = self._rank(ctx, found, floor, base, k)
            if not fits:
                return found, rounds, {"reason": "no candidates left"}
            rounds.append(fits)
            best = fits[0]
            if best.delta_bic <= self.threshold:
                return found, rounds, {"reason": "best remaining candidate below threshold", "effect": best.name,
                                       "delta_bic": best.delta_bic}
            cand = next(c for c in self.candidates if c.name == best.name)
            found = _with_theta([c for c, _ in found] + [cand], best.theta)
            base, k = best.res, best.k
        return found, rounds, {"reason": "cap", "max_effects": self.max_effects}

    def _steps(self, found, rounds, gap_ctx: Context, g_base, g_floor) -> tuple[list, dict, object]:
        """Per round: the gaps (force replay, trajectory replay) on the gap log with the effects
        found so far, as that round's joint fit has them; the last model's residual and vehicle."""
        steps, g_after, veh = [], g_base, self.vehicle
        for i, fit in enumerate(r[0] for r in rounds[:len(found)]):
            sub = _with_theta([c for c, _ in found[:i + 1]], fit.theta)
            g_after = residuals(gap_ctx, joint(sub[:-1], sub[-1][0]).predict(gap_ctx, fit.theta))
            veh = self.vehicle
            for c, th in sub:
                veh = with_effect(veh, c.name, {p.name: float(v) for p, v in zip(c.parameters, th)})
            steps.append({"step": i + 1, "effect": fit.name, "score": fit.delta_bic, "delta_bic": fit.delta_bic,
                          "parameters": _split(fit.parameters(), sub), "gap_after": gap(g_after, g_floor),
                          "gap_after_trajectory": trajectory_gap(gap_ctx.data, veh), "rms_after": rms(g_after)})
        return steps, g_after, veh

    def fit(self, logs) -> "Diagnoser":
        logs = list(logs)
        if not logs:
            raise ZgtoolError("diagnose: needs at least one log")
        held_out = len(logs) > 1
        ctx = Context(prepare(logs[0], self.vehicle, cutoff_hz=self.cutoff_hz), self.vehicle)
        base = residuals(ctx, ctx.base)
        floor = noise_floor(base)
        gap_ctx = Context(prepare(logs[1], self.vehicle, cutoff_hz=self.cutoff_hz), self.vehicle) if held_out else ctx
        g_base = residuals(gap_ctx, gap_ctx.base)
        g_floor = noise_floor(g_base) if held_out else floor
        found, rounds, stopped = self._search(ctx, floor, base)
        steps, g_after, veh = self._steps(found, rounds, gap_ctx, g_base, g_floor)
        final = rounds[len(found) - 1][0] if found else None
        # the effects as the last joint fit has them (every one refitted with all the others)
        effects = tuple({"effect": c.name, "parameters": _split(final.parameters(), found)[c.name],
                         "model_values": dict(veh.effects[c.name]), "found_at_step": i + 1,
                         "score": steps[i]["score"], "gap_after": steps[i]["gap_after"],
                         "gap_after_trajectory": steps[i]["gap_after_trajectory"]}
                        for i, (c, _) in enumerate(found))
        self.fits_, self.rounds_, self.vehicle_ = rounds[0], rounds, veh
        ranking = tuple({"effect": f.name, "score": f.delta_bic, "delta_bic": f.delta_bic, "bic": f.bic,
                         "parameters": f.parameters(), "clears_threshold": f.delta_bic > self.threshold}
                        for f in rounds[0])
        traj_before = trajectory_gap(gap_ctx.data, self.vehicle)
        self.result_ = DiagnoseResult(
            effect=effects[0]["effect"] if effects else "none",
            parameters=effects[0]["parameters"] if effects else {},
            gap_before=gap(g_base, g_floor), gap_after=gap(g_after, g_floor), ranking=ranking,
            threshold_delta_bic=self.threshold, rms_before=rms(g_base), rms_after=rms(g_after),
            noise_floor=g_floor, disagreement=disagreement(ctx, base, floor),
            fit_log=str(logs[0].source), gap_log=str(logs[min(1, len(logs) - 1)].source), held_out=held_out,
            effects=effects, steps=tuple(steps), stopped=stopped, gap_before_trajectory=traj_before,
            gap_after_trajectory=steps[-1]["gap_after_trajectory"] if steps else traj_before,
            series={"t_s": gap_ctx.data.t_s[gap_ctx.data.use],
                    "before": {n: r for n, r in g_base.items() if not n.startswith("servo")},
                    "after": {n: r for n, r in g_after.items() if not n.startswith("servo")}})
        self.effect_ = self.result_.effect
        self.parameters_ = self.result_.parameters
        self.effects_ = self.result_.effects_table()
        return self


def _with_theta(cands, theta) -> list:
    """[(Candidate, its slice of a joint fit's theta)], in order."""
    sizes = np.cumsum([0] + [len(c.parameters) for c in cands])
    return [(c, np.asarray(theta[a:b])) for c, a, b in zip(cands, sizes[:-1], sizes[1:])]


def _split(params: dict, found) -> dict:
    """A joint fit's parameter dict, per effect."""
    return {c.name: {p.name: params[p.name] for p in c.parameters} for c, _ in found}


def diagnose_paths(vehicle, paths, threshold_delta_bic: float = DETECTION_DELTA_BIC) -> DiagnoseResult:
    """Read the logs (CSV or ULog) and diagnose them: ``zgtool diagnose``'s library side."""
    from zgtool.io import read_log

    logs = [read_log(p) for p in paths]
    return Diagnoser(vehicle, threshold_delta_bic).fit(logs).result_
