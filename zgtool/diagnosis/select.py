"""Fit every candidate effect to the force-replay residual and name the one the data support.

One noise model (``zgtool.diagnosis.noise``) weighs every channel in the fit, the score and the gap:
each residual sample is divided by its sigma (measurement noise and model floor). Nuisances come
first (``zgtool.diagnosis.candidates``): the command skew is fitted on the model as given, and the
thrust-curve correction is profiled out in closed form inside every evaluation (a ridge whose
prior is the stand fit's local uncertainty), so every candidate is ranked against the corrected
baseline and none is credited with what the nuisances explain.

Each candidate's 1-3 parameters are fitted by bounded non-linear least squares (trust-region
reflective, scipy ``least_squares``) from the best of a few starting points. The score is the
Bayesian information criterion with the noise model's Gaussian likelihood (Schwarz 1978; Burnham
& Anderson, Model Selection and Multimodel Inference, 2nd ed., sec. 6.4): the drop
Delta = chi2_eff(model as given) - chi2_eff(candidate) - k ln N_eff, where chi2_eff counts each
low-passed sample by the independent fraction of the noise model (2 B / rate; Bendat & Piersol,
Random Data, 4th ed., eq. 8.52) and N_eff is the effective sample count of the channels the
candidate can move (the penalty of a sensor effect is paid on the sensor channels, of a servo
effect on the servo channels).

An effect is named only if (1) its drop clears ``DETECTION_DELTA_BIC`` and (2) it removes at least
``GAP_MARGIN`` of the squared physical gap: the gap over the force and sensor channels
(``PHYSICAL_KINDS``) with the forces driven by the modelled servo positions (a force replay
without read-back), g^2 shrinking to at most (1 - GAP_MARGIN) of itself. A candidate
that only fits the servo read-back better, or whose fit leaves the forces where they were, is not
an explanation of the flight. Otherwise ``"none"``, with the best candidate and why.

Several effects are found in turn (forward stepwise selection; Burnham & Anderson sec. 3.4 on
its limits): the winner is added to the model, the remaining candidates are refitted jointly
with it (``candidates.joint``), at most ``MAX_EFFECTS`` times.

Each parameter's 95 % interval allows for model-form error (``zgtool.diagnosis.intervals``): the
larger of the Fisher variance (inflated by the flight-wide misfit) and a Newey-West sandwich of
the residual, plus the thrust curve's uncertainty propagated as a Gaussian process over command;
calibrated as coverage on perturbed flights (benchmarks/diagnose_calibration.py).

The trajectory gap is also shown: short open-loop simulations re-initialised from the logged
state (``zgtool.diagnosis.replay.trajectory_replay``), RMS of the NED velocity error at the window
ends (m/s), with the model before and after the found effects.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from zgtool.diagnosis.candidates import (PHYSICAL_KINDS, SKEW, Candidate, Context, Parameter, Prediction,
                                        candidates_for, joint)
from zgtool.diagnosis.intervals import parameter_variance
from zgtool.diagnosis.replay import WINDOW_S, prepare, trajectory_replay, vehicle_plant
from zgtool.errors import ZgtoolError

#: Information a candidate must add to be named (BIC drop, in the noise model's units). Kass &
#: Raftery (JASA 90(430), 1995, sec. 3.2) call a drop above 10 "very strong" evidence; 30 leaves
#: room for model-form error the noise model does not cover. It does not decide alone: on 50 clean
#: flights with nuisances perturbed within their uncertainty (benchmarks/diagnose_calibration.py:
#: bootstrapped stand curve, sensor noise 0.1-3x, one-sample command or state skew, a third
#: without read-back) 14 reached drops of 36-74, and none of them shrank the physical gap by
#: GAP_MARGIN: 0/50 named (95 % upper bound 6 %). The three clean foreign flights: best drop < 0.
DETECTION_DELTA_BIC = 30.0
#: The share of the squared physical gap (the mean square of the normalised residual) a named
#: effect must remove. A quarter: an effect that explains less than that of what the forces and
#: sensors disagree by is not the explanation of the flight, whatever the servo channels say.
GAP_MARGIN = 0.25
#: Effects found in turn at most (each one re-runs the whole ranking).
MAX_EFFECTS = 3
#: Confidence level of the parameter intervals: +-1.96 sigma, normal approximation.
Z95 = 1.959964


def lag1(r: np.ndarray) -> float:
    r = r - r.mean()
    den = float(r @ r)
    return float(r[1:] @ r[:-1]) / den if den > 0 else 0.0


def effective_n(r: np.ndarray) -> float:
    """N_eff = N (1 - rho)/(1 + rho) of an AR(1) series (Wilks, Statistical Methods in the
    Atmospheric Sciences, 3rd ed., eq. 5.12), rho clipped to [0, 0.99]."""
    rho = min(max(lag1(r), 0.0), 0.99)
    return r.size * (1.0 - rho) / (1.0 + rho)


def weighted(ctx: Context, res: dict[str, np.ndarray], kinds=None) -> tuple[np.ndarray, dict, dict]:
    """(least-squares vector, channel -> normalised residual, nuisances profiled out): each
    channel divided by its sigma; out of acc_z the thrust-curve correction (ridge: minimises
    sum r^2 + |c|^2 / f, f the independent fraction, so that the prior counts against the
    effective samples; its coefficients appended as prior residuals); out of the sensor channels
    the skew of the navigation states against the accelerometer (at most one sample, SPEC 4.1;
    to first order the kinematic specific force's rate times the skew)."""
    f = ctx.data.independent
    out = {n: r / ctx.sigma[n] for n, r in res.items() if kinds is None or n.split("_")[0] in kinds}
    coef = np.zeros(ctx.thrust_basis.shape[1])
    if "acc_z" in out:
        out["acc_z"], coef = ctx.profile_thrust(out["acc_z"])
    skew = 0.0
    sens = [f"sens_{a}" for a in "xyz" if f"sens_{a}" in out]
    if sens:
        cols = [ctx.kin_rate[:, "xyz".index(n[-1])] / ctx.sigma[n] for n in sens]
        den = sum(float(c @ c) for c in cols)
        skew = float(np.clip(sum(float(c @ out[n]) for c, n in zip(cols, sens)) / den, -ctx.dt_s, ctx.dt_s)) if den else 0.0
        for c, n in zip(cols, sens):
            out[n] = out[n] - skew * c
    vec = np.concatenate([*out.values(), coef / math.sqrt(f)])
    return vec, out, {"thrust_correction_coefficients": coef.tolist(), "state_skew_s": skew}


def chi2_eff(ctx: Context, vec: np.ndarray) -> float:
    """The score's currency: independent-sample-weighted chi^2 (prior terms included)."""
    return ctx.data.independent * float(vec @ vec)


def physical_gap(ctx: Context, pred: Prediction) -> float:
    """RMS over the force and sensor channels of the residual in noise-model units (1 = noise only)."""
    _, out, _ = weighted(ctx, ctx.residuals(pred), PHYSICAL_KINDS)
    return float(math.sqrt(np.mean([np.mean(r * r) for r in out.values()])))


def rms(res: dict[str, np.ndarray]) -> dict[str, float]:
    return {n: float(np.sqrt(np.mean(r * r))) for n, r in res.items()}


@dataclass
class CandidateFit:
    name: str
    theta: np.ndarray
    sigma: np.ndarray
    res: dict[str, np.ndarray]
    chi2: float
    k: int
    params: tuple[Parameter, ...]
    moved: tuple[str, ...]          # channels the candidate can move
    nuisances: dict                 # profiled nuisances (thrust-curve correction, state skew)
    ambiguity: tuple[float, ...] = ()   # per parameter: half-width no fit can resolve (added to the interval)
    cand: Candidate | None = None       # the library's candidate fitted (without the effects found before it)
    jac: np.ndarray | None = field(default=None, repr=False)   # d(weighted residual)/d(normalised parameter)
    fun: np.ndarray | None = field(default=None, repr=False)   # weighted residual at the optimum
    delta_bic: float = 0.0
    gap_after: float | None = None
    named: bool = False
    why: str = ""

    def parameters(self, nuisances: bool = False) -> dict:
        """Value, unit and 95 % interval (clipped to the physical bounds; the whole bound range
        when the data do not constrain the parameter at all). A delay fitted with the command
        skew: what the data fix is their sum, so the interval is centred there and spans the
        skew's range (at most one sample either way, SPEC 4.1)."""
        out = {}
        skew = next((float(v) for p, v in zip(self.params, self.theta) if p.name == SKEW), 0.0)
        for p, v, s, w in zip(self.params, self.theta, self.sigma, self.ambiguity or (0.0,) * len(self.params)):
            if (p.name == SKEW) != nuisances:
                continue
            centre = float(v) + (skew if w > 0.0 else 0.0)
            a, b = (p.lo, p.hi) if not np.isfinite(s) else (max(p.lo, centre - Z95 * s - w),
                                                             min(p.hi, centre + Z95 * s + w))
            out[p.name] = {"value": float(v), "unit": p.unit, "interval": [float(a), float(b)],
                           "std": float(s) if np.isfinite(s) else None, "identified": bool(np.isfinite(s))}
        return out


def _objective(ctx: Context, cand: Candidate, lo, span):
    def fun(z):
        return weighted(ctx, ctx.residuals(cand.predict(ctx, lo + span * z)))[0]
    return fun


def _moved(ctx: Context, cand: Candidate, theta, res: dict[str, np.ndarray]) -> tuple[str, ...]:
    """Channels whose prediction the candidate changes: those its parameters move at all."""
    base = ctx.residuals(ctx.base)
    return tuple(n for n in res if np.max(np.abs(res[n] - base[n])) > 1e-9 * (1.0 + np.max(np.abs(base[n]))))


def fit_candidate(ctx: Context, cand: Candidate) -> CandidateFit:
    """Least-squares fit of one candidate's parameters (normalised to [0, 1] inside the bounds)."""
    lo = np.array([p.lo for p in cand.parameters])
    span = np.array([p.hi - p.lo for p in cand.parameters])
    fun = _objective(ctx, cand, lo, span)
    starts = [np.clip((np.array(g) - lo) / span, 0.0, 1.0) for g in itertools.product(*(p.grid for p in cand.parameters))]
    # Started off the bounds: the trust region's affine scaling (Coleman & Li, SIAM J. Optim. 6(2),
    # 1996) takes no step out of a start on a bound.
    z0 = np.clip(min(starts, key=lambda z: float(np.sum(fun(z) ** 2))), 1e-3, 1.0 - 1e-3)
    sol = least_squares(fun, z0, bounds=(0.0, 1.0), diff_step=1e-4, max_nfev=1 if cand.linear else 40,
                        method="trf", x_scale=1.0)
    if cand.linear:   # affine prediction: one Gauss-Newton step from any point is the optimum
        step = np.linalg.lstsq(sol.jac, -sol.fun, rcond=None)[0]
        sol = least_squares(fun, np.clip(z0 + step, 0.0, 1.0), bounds=(0.0, 1.0), diff_step=1e-4, max_nfev=1)
    theta = lo + span * sol.x
    res = ctx.residuals(cand.predict(ctx, theta))
    vec, _, nuis = weighted(ctx, res)
    chi2 = chi2_eff(ctx, vec)
    k = sum(p.name != SKEW for p in cand.parameters)
    n_eff = ctx.data.independent * sum(r.size for r in res.values())
    # Fisher information f J^T J (normalised units) inflated by the reduced chi^2 when the fit
    # leaves more than the noise model allows, the residual-based sandwich, and the thrust curve's
    # uncertainty propagated (zgtool.diagnosis.intervals): model-form error widens the interval.
    inflate = max(1.0, chi2 / max(n_eff - len(theta), 1.0))
    n_time = int(ctx.data.use.sum())
    bz, bp = ctx.curve_columns()
    curve = np.zeros((vec.size, bz.shape[1]))
    iz = list(res).index("acc_z")
    curve[iz * n_time:(iz + 1) * n_time] = bz
    curve[vec.size - bp.shape[0]:] = bp
    var = parameter_variance(sol.jac, sol.fun, n_time, bp.shape[0], ctx.data.independent, inflate, curve)
    sigma = np.sqrt(var) * span
    # A parameter the residual does not move at all (e.g. the vortex-ring loss in a flight that
    # never descends near v_h under thrust) is unidentified, not known exactly.
    col = np.linalg.norm(sol.jac, axis=0)
    sigma[col <= 1e-9 * max(float(col.max()), 1e-300)] = np.inf
    # A pure delay and the logger's command skew (at most one sample, SPEC 4.1) move the same
    # channels the same way: the delay is known only to within that sample of their sum.
    ambiguity = tuple(ctx.dt_s if p.name == "delay_s" else 0.0 for p in cand.parameters)
    return CandidateFit(cand.name, theta, sigma, res, chi2, k, cand.parameters, _moved(ctx, cand, theta, res), nuis,
                        ambiguity, jac=sol.jac, fun=sol.fun)


def best_law(fits: list[CandidateFit]) -> list[CandidateFit]:
    """One fit per effect, best drop first: of an effect offered with several laws (rotor_inflow:
    linear in climb speed, or momentum theory), the law the data support best."""
    kept = {}
    for f in sorted(fits, key=lambda f: -f.delta_bic):
        kept.setdefault(f.name, f)
    return list(kept.values())


def score(ctx: Context, fits: list[CandidateFit], base_chi2: float, base_k: int = 0) -> None:
    """BIC drop of each candidate against the model as given (``base_k`` parameters already in
    it), the penalty counted on the effective samples of the channels the candidate moves."""
    n = int(ctx.data.use.sum())
    for f in fits:
        n_eff = max(ctx.data.independent * n * max(len(f.moved), 1), 2.0)
        f.delta_bic = base_chi2 - f.chi2 - (f.k - base_k) * math.log(n_eff)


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
    noise_floor: dict           # channel -> median sigma of the noise model
    disagreement: dict          # phase -> channel -> residual RMS in noise-model units, model as given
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
                    "physical gap: RMS over the force and sensor channels (accelerometer, accelerometer minus "
                    "kinematics, rotor speed) of the residual in noise-model units (measurement noise and model "
                    "floor; 1 = noise only), forces driven by the modelled servo positions, thrust-curve "
                    "correction profiled out; gap_after with every effect in 'effects' added to the model",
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
    values = {k: v for k, v in values.items() if k != SKEW}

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


def disagreement(ctx: Context, base: dict[str, np.ndarray]) -> dict:
    """Where the model as given disagrees: RMS of the residual in noise-model units, per phase
    and physical channel (thrust-curve correction profiled out)."""
    _, out, _ = weighted(ctx, base, PHYSICAL_KINDS)
    mode = ctx.data.mode[ctx.data.use]
    table = {}
    for phase in dict.fromkeys(mode):
        sel = mode == phase
        if sel.sum() >= 3:
            table[str(phase) or "all"] = {n: float(np.sqrt(np.mean(r[sel] ** 2))) for n, r in out.items()}
    return table


def _skew_only(dt_s: float) -> Candidate:
    return Candidate("command_skew", (Parameter(SKEW, -dt_s, dt_s, (-0.5 * dt_s, 0.0, 0.5 * dt_s)),),
                     lambda th: {"servo": {"skew": float(th[0])}})


class Diagnoser:
    """``Diagnoser(vehicle).fit(logs)``: name, fit and check the model's missing effect(s).

    Fitted on the first log; with more logs the gap before/after is measured on the second
    (held out), with the parameters fixed. Effects are found in turn (module docstring).
    ``wind_ned_mps``: the mean wind the logs were flown in, measured at the site (NED, m/s): drag
    acts on the air speed, and in wind the lateral drag area becomes observable on a vertical
    mission (in still air the lateral air speed stays well under 1 m/s)."""

    def __init__(self, vehicle, threshold_delta_bic: float = DETECTION_DELTA_BIC, candidates=None,
                 cutoff_hz: float = 2.0, max_effects: int = MAX_EFFECTS, gap_margin: float = GAP_MARGIN,
                 wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        self.vehicle = vehicle
        self.threshold = threshold_delta_bic
        self.names = None if candidates is None else tuple(c if isinstance(c, str) else c.name for c in candidates)
        self.cutoff_hz = cutoff_hz
        self.max_effects = max_effects
        self.gap_margin = gap_margin
        self.wind_ned_mps = tuple(float(w) for w in wind_ned_mps)

    def context(self, log) -> tuple[Context, dict]:
        """The log prepared, its command skew fitted on the model as given (the first nuisance)."""
        data = prepare(log, self.vehicle, cutoff_hz=self.cutoff_hz, wind_ned_mps=self.wind_ned_mps)
        first = Context(data, self.vehicle)
        skew = fit_candidate(first, _skew_only(first.dt_s))
        ctx = Context(data, self.vehicle, skew_s=float(skew.theta[0]))
        return ctx, {SKEW: float(skew.theta[0]), "bridged_samples": data.bridged_samples,
                     "used_samples": int(data.use.sum()), "independent_fraction": data.independent}

    def _library(self, ctx: Context) -> tuple[Candidate, ...]:
        lib = candidates_for(ctx.dt_s)
        return lib if self.names is None else tuple(c for c in lib if c.name in self.names)

    def _judge(self, ctx: Context, found, fits, base_gap: float) -> CandidateFit | None:
        """The first candidate (best drop first) that clears the threshold and removes the stated
        share of the physical gap's excess; each candidate tried is told why it was not named."""
        for f in fits[:3]:
            if f.delta_bic <= self.threshold:
                f.why = f"BIC drop {f.delta_bic:.1f} does not clear {self.threshold:g}"
                return None
            cand = joint(found, f.cand)
            f.gap_after = physical_gap(ctx, cand.predict(ctx, f.theta, physical=True))
            removed = 1.0 - (f.gap_after / base_gap) ** 2 if base_gap > 0 else 0.0
            if removed >= self.gap_margin:
                f.named, f.why = True, f"BIC drop {f.delta_bic:.1f}; removes {removed:.0%} of the squared physical gap"
                return f
            f.why = (f"physical gap {base_gap:.3g} -> {f.gap_after:.3g} removes {removed:.0%} of its square; "
                     f"needs {self.gap_margin:.0%}")
        return None

    def _search(self, ctx: Context) -> tuple[list, list, list, dict]:
        """Effects in turn: each round refits the found ones together with every remaining
        candidate (``candidates.joint``) and keeps the first that passes ``_judge``. Returns the
        effects found, every round's fits, the fit named in each round (not always the round's best
        drop: ``_judge`` may pass over it) and why the search stopped."""
        found, rounds, winners, k = [], [], [], 0
        base_chi2 = chi2_eff(ctx, weighted(ctx, ctx.residuals(ctx.base))[0])
        base_gap = physical_gap(ctx, ctx.predict_spec({}, physical=True))
        while len(found) < self.max_effects:
            taken = {c.name for c, _ in found}
            fits = []
            for c in self._library(ctx):
                if c.name not in taken:
                    fits.append(dataclasses.replace(fit_candidate(ctx, joint(found, c)), cand=c))
            if not fits:
                return found, rounds, winners, {"reason": "no candidates left"}
            score(ctx, fits, base_chi2, k)
            fits = best_law(fits)
            rounds.append(fits)
            best = self._judge(ctx, found, fits, base_gap)
            if best is None:
                return found, rounds, winners, {"reason": "no remaining candidate both clears the threshold and shrinks the "
                                                 "physical gap", "effect": fits[0].name,
                                       "delta_bic": fits[0].delta_bic, "why": fits[0].why}
            winners.append(best)
            found = _with_theta([c for c, _ in found] + [best.cand], best.theta)
            base_chi2, k, base_gap = best.chi2, best.k, best.gap_after
        return found, rounds, winners, {"reason": "cap", "max_effects": self.max_effects}

    def _steps(self, found, winners, gap_ctx: Context) -> tuple[list, Prediction, object]:
        """Per round: the gaps (physical force replay, trajectory replay) on the gap log with the
        effects found so far, as that round's joint fit has them; the last prediction and vehicle."""
        steps, pred, veh = [], gap_ctx.predict_spec({}, physical=True), self.vehicle
        for i, fit in enumerate(winners):
            sub = _with_theta([c for c, _ in found[:i + 1]], fit.theta)
            pred = joint(sub[:-1], sub[-1][0]).predict(gap_ctx, fit.theta, physical=True)
            veh = self.vehicle
            for c, th in sub:
                values = {p.name: float(v) for p, v in zip(c.parameters, th) if p.name != SKEW}
                if c.law == "momentum":   # the plant has the linear law only: its closest slope
                    values = gap_ctx.plant_inflow(values["solidity_lift_slope"])
                veh = with_effect(veh, c.name, values)
            steps.append({"step": i + 1, "effect": fit.name, "score": fit.delta_bic, "delta_bic": fit.delta_bic,
                          "parameters": _split(fit.parameters(), sub), "gap_after": physical_gap(gap_ctx, pred),
                          "gap_after_trajectory": trajectory_gap(gap_ctx.data, veh),
                          "rms_after": rms(gap_ctx.residuals(pred)), "why": fit.why})
        return steps, pred, veh

    def fit(self, logs) -> "Diagnoser":
        logs = list(logs)
        if not logs:
            raise ZgtoolError("diagnose: needs at least one log")
        held_out = len(logs) > 1
        ctx, nuisances = self.context(logs[0])
        gap_ctx = self.context(logs[1])[0] if held_out else ctx
        found, rounds, winners, stopped = self._search(ctx)
        steps, pred_after, veh = self._steps(found, winners, gap_ctx)
        final = winners[-1] if found else None
        # the effects as the last joint fit has them (every one refitted with all the others)
        effects = tuple({"effect": c.name, **({"law": c.law} if c.law else {}), "parameters": _split(final.parameters(), found)[c.name],
                         "model_values": dict(veh.effects[c.name]), "found_at_step": i + 1,
                         "score": steps[i]["score"], "gap_after": steps[i]["gap_after"],
                         "gap_after_trajectory": steps[i]["gap_after_trajectory"]}
                        for i, (c, _) in enumerate(found))
        if final is not None:
            nuisances[SKEW] = final.parameters(nuisances=True).get(SKEW, {}).get("value", nuisances[SKEW])
        if rounds:
            nuisances.update(final.nuisances if final is not None else
                             weighted(ctx, ctx.residuals(ctx.base))[2])
        self.fits_, self.rounds_, self.vehicle_ = rounds[0], rounds, veh
        ranking = tuple({"effect": f.name, **({"law": f.cand.law} if f.cand is not None and f.cand.law else {}),
                         "score": f.delta_bic, "delta_bic": f.delta_bic, "chi2": f.chi2,
                         "parameters": f.parameters(), "clears_threshold": f.delta_bic > self.threshold,
                         "gap_after": f.gap_after, "named": f.named, "why": f.why,
                         "channels_moved": list(f.moved)} for f in rounds[0])
        pred_before = gap_ctx.predict_spec({}, physical=True)
        g_base, g_after = gap_ctx.residuals(pred_before), gap_ctx.residuals(pred_after)
        traj_before = trajectory_gap(gap_ctx.data, self.vehicle)
        self.result_ = DiagnoseResult(
            effect=effects[0]["effect"] if effects else "none",
            parameters=effects[0]["parameters"] if effects else {},
            gap_before=physical_gap(gap_ctx, pred_before), gap_after=physical_gap(gap_ctx, pred_after),
            ranking=ranking, threshold_delta_bic=self.threshold, rms_before=rms(g_base), rms_after=rms(g_after),
            noise_floor={n: float(np.median(s)) for n, s in gap_ctx.sigma.items()},
            disagreement=disagreement(ctx, ctx.residuals(ctx.base)),
            fit_log=str(logs[0].source), gap_log=str(logs[min(1, len(logs) - 1)].source), held_out=held_out,
            effects=effects, steps=tuple(steps), stopped=stopped, gap_before_trajectory=traj_before,
            gap_after_trajectory=steps[-1]["gap_after_trajectory"] if steps else traj_before,
            extra={"nuisances": nuisances, "gap_margin": self.gap_margin},
            series={"t_s": gap_ctx.data.t_s[gap_ctx.data.use],
                    "before": {n: r for n, r in g_base.items() if n.split("_")[0] in PHYSICAL_KINDS},
                    "after": {n: r for n, r in g_after.items() if n.split("_")[0] in PHYSICAL_KINDS}})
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
    return {c.name: {p.name: params[p.name] for p in c.parameters if p.name in params} for c, _ in found}


def diagnose_paths(vehicle, paths, threshold_delta_bic: float = DETECTION_DELTA_BIC,
                   wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> DiagnoseResult:
    """Read the logs (CSV or ULog) and diagnose them: ``zgtool diagnose``'s library side."""
    from zgtool.io import read_log

    logs = [read_log(p) for p in paths]
    return Diagnoser(vehicle, threshold_delta_bic, wind_ned_mps=wind_ned_mps).fit(logs).result_
