"""`zgtool tune`: cascaded PID per axis on the linearized model, by deterministic optimization.

Order (seed "Attitude Control": the rate loop inside the angle loop): for roll, pitch and yaw the
rate PID is tuned first, then the angle gain around the closed rate loop; then the vertical
specific-force loop of the microgravity phase. Each step solves a small deterministic problem
with scipy.optimize (bounded scalar minimization and Brent root finding):

* rate loop: crossover w_c as high as the servo allows, i.e. at most the servo corner 1/tau
  (beyond it the flight computer's lag compensator has to ask for more deflection than the
  torque needs, |1 + j w tau| > sqrt 2, through a hard-limited servo with backlash) and no
  higher than the margins allow; at that w_c the derivative ratio maximizes the disk margin and
  the integral is the largest that keeps the margins (PI zero at most INTEGRAL_MAX of w_c);
* angle loop: proportional, crossover at most a third of the rate crossover (cascade separation)
  and as high as the margins allow;
* the actuator path is the simulator's: mixer and static inversion (unity, measured by
  `zgtool.tuning.linearize`), the flight computer's servo-lag compensator, the servo lag, one
  sample of delay; the PID differentiates the measurement (`zgtool.control.pid`), so the loop
  L is C P but the setpoint sees only kp + ki / s;
* yaw is tuned at hover, where dQ/dT is large; in the coast (0 N) the reaction torque is even in
  blade pitch, dQ/dT is near zero and the yaw loop gain collapses (see `coast_yaw_note`);
* vertical loop: PI inside the margins, kp chosen for the best disk margin; the accelerometer
  filter and the integral gain are the pair whose predicted coast g-level is lowest for the
  vehicle's sensor noise, servo lag and PWM rounding (`zgtool.tuning.zero_g`), unless the
  filter is given (then the largest integral gain the margins allow).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from zgtool.control.gains import AxisGains, GainSet, Pid
from zgtool.errors import ParameterError, ZgtoolError, require_in_range
from zgtool.flight.inversion import ServoCompensator
from zgtool.tuning import loops
from zgtool.tuning.linearize import OperatingPoint, operating_points
from zgtool.tuning.zero_g import FILTER_CANDIDATES_HZ, ZeroGDesign, design_zero_g, lead_actuator

INTEGRAL_MAX = 0.3       # PI zero at most 0.3 w_c: its phase lag at w_c stays under 17 deg
INTEGRAL_MIN = 0.1       # and at least 0.1 w_c: a torque disturbance decays within ~10 / w_c
CROSSOVER_FLOOR = 0.5    # margins may push the rate crossover down to half the servo limit, no more
DERIV_MAX = 1.5          # kd w_c / kp bound (derivative lead, limited by its filter)
AXES = ("roll", "pitch", "yaw")
#: Default settling limit (2 % band) in periods 2 pi / w_c of the loop's crossover: a
#: well-damped loop settles within about 2 (second-order rule t_s = 4 / (zeta w_n), Franklin,
#: Powell & Emami-Naeini 7th ed. eq. 3.68); the slow PI tail of the rate loop needs up to 3.
SETTLING_PERIODS = 3.0
#: Upper bounds of the specification's numbers: far past anything meaningful, they only keep
#: out values (inf, 1e308) the tuner's root finders cannot handle.
SPEC_MAX_DB, SPEC_MAX_HZ, SPEC_MAX_PCT, SPEC_MAX_S = 60.0, 1000.0, 1000.0, 1000.0


@dataclass(frozen=True)
class TuneSpec:
    phase_margin_deg: float = 45.0
    gain_margin_db: float = 6.0
    rate_crossover_hz: float | None = None     # None: as high as the servo allows
    angle_ratio_max: float = 1.0 / 3.0          # angle crossover / rate crossover
    rate_overshoot_pct: float = 35.0
    angle_overshoot_pct: float = 20.0
    rate_settling_s: float | None = None        # None: SETTLING_PERIODS crossover periods
    angle_settling_s: float | None = None
    derivative_cutoff_hz: float = 20.0
    accel_filter_hz: float | None = None        # None: chosen for the sensor (zgtool.tuning.zero_g)

    def __post_init__(self):
        require_in_range("phase_margin_deg", self.phase_margin_deg, 0.0, 90.0, "deg", lo_open=True, hi_open=True)
        require_in_range("gain_margin_db", self.gain_margin_db, 0.0, SPEC_MAX_DB, "dB", lo_open=True)
        if self.rate_crossover_hz is not None:
            require_in_range("rate_crossover_hz", self.rate_crossover_hz, 0.0, SPEC_MAX_HZ, "Hz", lo_open=True)
        require_in_range("angle_ratio_max", self.angle_ratio_max, 0.0, 1.0, lo_open=True)
        require_in_range("rate_overshoot_pct", self.rate_overshoot_pct, 0.0, SPEC_MAX_PCT, "%", lo_open=True)
        require_in_range("angle_overshoot_pct", self.angle_overshoot_pct, 0.0, SPEC_MAX_PCT, "%", lo_open=True)
        for name in ("rate_settling_s", "angle_settling_s"):
            if getattr(self, name) is not None:
                require_in_range(name, getattr(self, name), 0.0, SPEC_MAX_S, "s", lo_open=True)
        require_in_range("derivative_cutoff_hz", self.derivative_cutoff_hz, 0.0, SPEC_MAX_HZ, "Hz", lo_open=True)
        if self.accel_filter_hz is not None:   # None: chosen by the 0-g trade (zgtool.tuning.zero_g)
            require_in_range("accel_filter_hz", self.accel_filter_hz, 0.0, SPEC_MAX_HZ, "Hz", lo_open=True)


@dataclass(frozen=True)
class LoopReport:
    name: str
    gains: Pid
    crossover_hz: float
    phase_margin_deg: float
    gain_margin_db: float
    disk_margin: float
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float
    #: margins with the plant's servo time constant at 0.7 and 1.3 times nominal
    tau_sensitivity: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("crossover_hz", "phase_margin_deg", "gain_margin_db", "disk_margin",
                                           "rise_time_s", "overshoot_pct", "settling_time_s")}
        d = {k: (None if not math.isfinite(v) else v) for k, v in d.items()}
        return {"gains": {"kp": self.gains.kp, "ki": self.gains.ki, "kd": self.gains.kd}, **d,
                "tau_sensitivity": self.tau_sensitivity}


@dataclass(frozen=True)
class TuneResult:
    gains: GainSet
    loops: dict            # "roll.rate", "roll.angle", ..., "vertical_accel" -> LoopReport
    hover: OperatingPoint
    coast: OperatingPoint
    spec: TuneSpec
    servo_limit_hz: float
    #: python-control loops: name -> (open loop L, closed loop), for the figures
    linear: dict = field(default_factory=dict, compare=False, repr=False)
    #: the 0-g loop's noise trade (None when the accelerometer filter was given)
    zero_g: ZeroGDesign | None = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict:
        out = {}
        for axis in AXES:
            r, a = self.loops[f"{axis}.rate"], self.loops[f"{axis}.angle"]
            g = getattr(self.gains, axis)
            out[axis] = {"rate": {"kp": g.rate.kp, "ki": g.rate.ki, "kd": g.rate.kd},
                         "angle": {"kp": g.angle.kp, "ki": g.angle.ki, "kd": g.angle.kd},
                         **{k: {"rate": _fin(getattr(r, k)), "angle": _fin(getattr(a, k))}
                            for k in ("phase_margin_deg", "gain_margin_db", "crossover_hz", "disk_margin",
                                      "rise_time_s", "overshoot_pct", "settling_time_s")},
                         "loops": {"rate": r.to_dict(), "angle": a.to_dict()}}
        v = self.gains.vertical_accel
        out["vertical_accel"] = {"kp": v.kp, "ki": v.ki, "kd": v.kd,
                                 "loop": self.loops["vertical_accel"].to_dict(),
                                 "ramp_error_per_mps3_s": 1.0 / v.ki}
        out["derivative_cutoff_hz"] = self.gains.derivative_cutoff_hz
        out["accel_filter_hz"] = self.gains.accel_filter_hz
        out["servo_lead_hz"] = self.gains.servo_lead_hz
        out["observer_hz"] = self.gains.observer_hz
        out["zero_g_trade"] = None if self.zero_g is None else self.zero_g.to_dict()
        out["servo_limit_hz"] = self.servo_limit_hz
        out["operating_points"] = {"hover": self.hover.to_dict(), "coast": self.coast.to_dict()}
        out["coast_yaw_note"] = coast_yaw_note(self.hover, self.coast)
        out["spec"] = {k: getattr(self.spec, k) for k in self.spec.__dataclass_fields__}
        return out

    def to_pandas(self):
        import pandas as pd
        rows = [{"loop": k, "kp": r.gains.kp, "ki": r.gains.ki, "kd": r.gains.kd,
                 **{c: v for c, v in r.to_dict().items() if c not in ("gains", "tau_sensitivity")}}
                for k, r in self.loops.items()]
        return pd.DataFrame(rows)


def _fin(v: float):
    return v if math.isfinite(v) else None


def coast_yaw_note(hover: OperatingPoint, coast: OperatingPoint) -> str:
    return (f"yaw effectiveness dQ/dT is {hover.yaw_effectiveness_m * 1e3:.1f} mm at hover and "
            f"{coast.yaw_effectiveness_m * 1e3:.1f} mm at 0 N; the yaw loop gain in the coast is "
            f"{coast.yaw_gain:.3f} of hover: yaw is practically uncontrolled in the microgravity phase "
            "(the reaction torque is even in blade pitch), so the yaw rate drifts open-loop there")


# ---------------------------------------------------------------- the optimizer's loops
@dataclass(frozen=True)
class _Axis:
    inertia: float
    gain: float
    act: loops.Actuator
    wd: float
    w: np.ndarray

    def plant(self, act=None) -> np.ndarray:
        act = self.act if act is None else act
        return self.gain * loops.actuator_fr(act, self.w) / (self.inertia * 1j * self.w)


def _rate_pid(ax: _Axis, wc: float, a: float, b: float, plant=None) -> Pid:
    """kp from |L(j wc)| = 1 for a PI zero at a wc and a derivative ratio b = kd wc / kp."""
    plant = ax.plant() if plant is None else plant
    shape = loops.pid_fr(1.0, a * wc, b / wc, ax.wd, np.array([wc]))
    p_wc = ax.gain * loops.actuator_fr(ax.act, np.array([wc])) / (ax.inertia * 1j * wc)
    kp = float(1.0 / abs(shape[0] * p_wc[0]))
    return Pid(kp=kp, ki=kp * a * wc, kd=kp * b / wc)


def _rate_margins(ax: _Axis, g: Pid, act=None) -> loops.Margins:
    return loops.margins_fr(loops.pid_fr(g.kp, g.ki, g.kd, ax.wd, ax.w) * ax.plant(act), ax.w)


def _best_b(ax: _Axis, wc: float, a: float) -> float:
    """Derivative ratio with the largest disk margin at (wc, a) (bounded Brent, deterministic)."""
    res = minimize_scalar(lambda b: -_rate_margins(ax, _rate_pid(ax, wc, a, b)).disk_margin,
                          bounds=(0.0, DERIV_MAX), method="bounded", options={"xatol": 1e-3})
    return float(res.x)


def _rate_slack(ax: _Axis, wc: float, a: float, spec: TuneSpec) -> tuple[float, Pid]:
    g = _rate_pid(ax, wc, a, _best_b(ax, wc, a))
    return _rate_margins(ax, g).feasible(spec.phase_margin_deg, spec.gain_margin_db), g


def tune_rate(ax: _Axis, spec: TuneSpec, wc_max: float, axis: str) -> Pid:
    a_min = INTEGRAL_MIN
    if _rate_slack(ax, wc_max, a_min, spec)[0] >= 0.0:
        wc = wc_max
    elif spec.rate_crossover_hz is not None:
        m = _rate_margins(ax, _rate_pid(ax, wc_max, a_min, _best_b(ax, wc_max, a_min)))
        raise ParameterError({"rate_crossover_hz": spec.rate_crossover_hz},
                             f"{axis} rate loop reaches only {m.phase_margin_deg:.1f} deg phase margin and "
                             f"{m.gain_margin_db:.1f} dB gain margin there (servo lag, compensator filter and "
                             f"{ax.act.delay_s * 1e3:.1f} ms sample delay); "
                             f"spec {spec.phase_margin_deg:g} deg / {spec.gain_margin_db:g} dB")
    else:
        lo = CROSSOVER_FLOOR * wc_max
        if _rate_slack(ax, lo, a_min, spec)[0] < 0.0:
            m = _rate_margins(ax, _rate_pid(ax, lo, a_min, _best_b(ax, lo, a_min)))
            raise ParameterError({"phase_margin_deg": spec.phase_margin_deg, "gain_margin_db": spec.gain_margin_db},
                                 f"the {axis} rate loop reaches at most {m.phase_margin_deg:.1f} deg and "
                                 f"{m.gain_margin_db:.1f} dB at {lo / (2 * math.pi):.3g} Hz, the lowest crossover "
                                 f"allowed ({CROSSOVER_FLOOR:g} of the servo limit), with integral action at "
                                 f"{a_min:g} of the crossover (limit: PI phase lag, servo lag, sample delay)")
        wc = 0.999 * brentq(lambda x: _rate_slack(ax, x, a_min, spec)[0], lo, wc_max, xtol=1e-3 * wc_max)
    if _rate_slack(ax, wc, INTEGRAL_MAX, spec)[0] >= 0.0:
        a = INTEGRAL_MAX
    else:
        a = max(a_min, 0.999 * brentq(lambda x: _rate_slack(ax, wc, x, spec)[0], a_min, INTEGRAL_MAX, xtol=1e-4))
    return _rate_slack(ax, wc, a, spec)[1]


def _rate_closed(ax: _Axis, g: Pid, act=None) -> np.ndarray:
    """Rate setpoint -> rate. The simulator's PID differentiates the measurement, not the error
    (`zgtool.control.pid`, derivative_on="measurement"): only kp + ki/s acts on the setpoint."""
    plant = ax.plant(act)
    L = loops.pid_fr(g.kp, g.ki, g.kd, ax.wd, ax.w) * plant
    return loops.pid_fr(g.kp, g.ki, 0.0, ax.wd, ax.w) * plant / (1.0 + L)


def tune_angle(ax: _Axis, rate: Pid, spec: TuneSpec, wc_rate: float, axis: str) -> Pid:
    """Proportional angle gain: the highest crossover <= angle_ratio_max * wc_rate with margins."""
    plant = _rate_closed(ax, rate) / (1j * ax.w)

    def slack(wc):
        kp = float(1.0 / abs(np.interp(math.log(wc), np.log(ax.w), np.abs(plant))))
        return loops.margins_fr(kp * plant, ax.w).feasible(spec.phase_margin_deg, spec.gain_margin_db), kp

    wc_max = spec.angle_ratio_max * wc_rate
    if slack(wc_max)[0] < 0.0:
        lo = wc_max / 100.0
        if slack(lo)[0] < 0.0:
            raise ParameterError({"phase_margin_deg": spec.phase_margin_deg},
                                 f"not reachable by the {axis} angle loop around its closed rate loop")
        wc_max = 0.999 * brentq(lambda x: slack(x)[0], lo, wc_max, xtol=1e-3 * wc_max)
    return Pid(kp=slack(wc_max)[1])


# ---------------------------------------------------------------- assembly and report
def _setup(vehicle, spec: TuneSpec, model=None):
    hover, coast = operating_points(vehicle, model)
    period = 1.0 / vehicle.imu.rate_hz
    tau = vehicle.servo.time_constant_s
    act = loops.Actuator(tau, tau, 2.0 * math.pi * ServoCompensator.DERIVATIVE_HZ, period)
    w = loops.grid(period)
    servo_limit = 1.0 / tau
    if spec.rate_crossover_hz is not None and 2.0 * math.pi * spec.rate_crossover_hz > servo_limit * (1 + 1e-9):
        raise ParameterError({"rate_crossover_hz": spec.rate_crossover_hz}, "above what the servo allows, "
                          f"its corner 1/(2 pi tau) = {servo_limit / (2 * math.pi):.3f} Hz "
                          f"(servo.time_constant_s = {tau:g} s)")
    wc_max = servo_limit if spec.rate_crossover_hz is None else 2.0 * math.pi * spec.rate_crossover_hz
    return hover, coast, act, w, wc_max


def _axes(vehicle, spec: TuneSpec, hover, act: loops.Actuator, w: np.ndarray) -> dict:
    wd = 2.0 * math.pi * spec.derivative_cutoff_hz
    gains = (hover.roll_gain, hover.pitch_gain, hover.yaw_gain)
    return {name: _Axis(inertia, g, act, wd, w) for name, inertia, g in zip(AXES, vehicle.airframe.inertia_kg_m2, gains)}


def _design(vehicle, spec: TuneSpec, model=None):
    """The 0-g loop first (its trade chooses the servo lead every loop flies), then each
    attitude axis with that lead."""
    hover, coast, act, w, wc_max = _setup(vehicle, spec, model)
    vertical, filter_hz, zero_g, lead_hz, observer_hz = _design_vertical(vehicle, spec, hover, act, w)
    act = lead_actuator(act, lead_hz)
    axes = _axes(vehicle, spec, hover, act, w)
    pids = {}
    for name, ax in axes.items():
        rate = tune_rate(ax, spec, wc_max, name)
        wc_rate = _rate_margins(ax, rate).crossover_radps
        pids[name] = AxisGains(rate=rate, angle=tune_angle(ax, rate, spec, wc_rate, name))
    gs = GainSet(**pids, vertical_accel=vertical, derivative_cutoff_hz=spec.derivative_cutoff_hz,
                 accel_filter_hz=filter_hz, servo_lead_hz=lead_hz, observer_hz=observer_hz, source="zgtool tune")
    return gs, hover, coast, act, w, axes, wc_max, zero_g


def _design_vertical(vehicle, spec: TuneSpec, hover, act, w):
    """The 0-g loop: (PI, accelerometer filter, trade or None, servo lead, observer) whose
    predicted level is lowest for the vehicle's sensor (zgtool.tuning.zero_g), at the given
    accelerometer filter when there is one. A fixed-pitch vehicle (no servo, no servo model)
    keeps the default lead and flies no observer."""
    pm, gm = spec.phase_margin_deg, spec.gain_margin_db
    filters = FILTER_CANDIDATES_HZ if spec.accel_filter_hz is None else (spec.accel_filter_hz,)
    design = design_zero_g(vehicle, hover.vertical_gain, act, w, pm, gm, filters)
    c = design.chosen
    return c.gains, c.filter_hz, design if spec.accel_filter_hz is None else None, c.lead_hz, c.observer_hz


def tune_gains(vehicle, spec: TuneSpec | None = None, model=None) -> GainSet:
    """The tuned GainSet only (what the simulator flies by default): deterministic, no report."""
    return _design(vehicle, spec or TuneSpec(), model)[0]


def linear_loops(gs: GainSet, vehicle_axes: dict, act: loops.Actuator, vertical_gain: float) -> dict:
    """python-control open loops: name -> (L, closed-loop reference step system)."""
    import control
    s = control.tf("s")
    out = {}
    for name, ax in vehicle_axes.items():
        g = getattr(gs, name)
        Lr = loops.rate_open_loop(g.rate.kp, g.rate.ki, g.rate.kd, ax.wd, ax.gain, ax.inertia, act)
        Tr = loops.rate_closed_loop(g.rate.kp, g.rate.ki, g.rate.kd, ax.wd, ax.gain, ax.inertia, act)
        La = control.minreal(loops.pid_tf(g.angle.kp, g.angle.ki, g.angle.kd, ax.wd) * Tr / s, verbose=False)
        out[f"{name}.rate"], out[f"{name}.angle"] = (Lr, Tr), (La, loops.closed(La))
    v = gs.vertical_accel
    wa = 2.0 * math.pi * gs.accel_filter_hz
    Lv = loops.pid_tf(v.kp, v.ki, v.kd, 1e3) * vertical_gain * loops.actuator_tf(act) / (s / wa + 1)
    out["vertical_accel"] = (Lv, loops.closed(Lv))
    return out


def _report(name: str, pid: Pid, L, T, w, t_end: float, sens: dict) -> LoopReport:
    import control
    gm, pm, _, _, wgc, _ = control.stability_margins(L)
    dm = float(control.disk_margins(L, w)[0])
    st = loops.step_metrics(T, t_end)
    return LoopReport(name=name, gains=pid, crossover_hz=float(wgc) / (2 * math.pi), phase_margin_deg=float(pm),
                      gain_margin_db=20 * math.log10(gm) if gm > 0 and math.isfinite(gm) else float("inf"),
                      disk_margin=dm, rise_time_s=st["rise_time_s"], overshoot_pct=st["overshoot_pct"],
                      settling_time_s=st["settling_time_s"], tau_sensitivity=sens)


def _sensitivity(ax: _Axis, g: AxisGains, act: loops.Actuator) -> tuple[dict, dict]:
    """Rate and angle margins with the plant's servo tau at 0.7x and 1.3x (compensator nominal)."""
    rate, angle = {}, {}
    for f in (0.7, 1.3):
        a = act.scaled(f)
        mr = _rate_margins(ax, g.rate, a)
        ma = loops.margins_fr(g.angle.kp * _rate_closed(ax, g.rate, a) / (1j * ax.w), ax.w)
        for d, m in ((rate, mr), (angle, ma)):
            d[f"tau_x{f:g}"] = {"phase_margin_deg": m.phase_margin_deg, "disk_margin": m.disk_margin,
                                "gain_margin_db": _fin(m.gain_margin_db), "crossover_hz": m.crossover_radps / (2 * math.pi)}
    return rate, angle


def _check(rep: LoopReport, spec: TuneSpec, overshoot: float, settling: float | None) -> None:
    settling = SETTLING_PERIODS / rep.crossover_hz if settling is None else settling
    if rep.overshoot_pct > overshoot or not rep.settling_time_s <= settling:
        raise ZgtoolError(f"{rep.name}: step response overshoot {rep.overshoot_pct:.1f} % / settling "
                          f"{rep.settling_time_s:.2f} s exceed the specification ({overshoot:g} %, {settling:g} s) "
                          f"at {spec.phase_margin_deg:g} deg phase margin")


def tune(vehicle, spec: TuneSpec | None = None, model=None) -> TuneResult:
    """Tune every loop and report gains, margins, disk margins, step metrics, tau sensitivity."""
    spec = spec or TuneSpec()
    gs, hover, coast, act, w, axes, wc_max, zero_g = _design(vehicle, spec, model)
    objs = linear_loops(gs, axes, act, hover.vertical_gain)
    reports = {}
    for name, ax in axes.items():
        g = getattr(gs, name)
        sr, sa = _sensitivity(ax, g, act)
        wc_r = _rate_margins(ax, g.rate).crossover_radps
        wc_a = loops.margins_fr(g.angle.kp * _rate_closed(ax, g.rate) / (1j * ax.w), ax.w).crossover_radps
        reports[f"{name}.rate"] = _report(f"{name}.rate", g.rate, *objs[f"{name}.rate"], w, 40.0 / wc_r, sr)
        reports[f"{name}.angle"] = _report(f"{name}.angle", g.angle, *objs[f"{name}.angle"], w, 40.0 / wc_a, sa)
        _check(reports[f"{name}.rate"], spec, spec.rate_overshoot_pct, spec.rate_settling_s)
        _check(reports[f"{name}.angle"], spec, spec.angle_overshoot_pct, spec.angle_settling_s)
    vs = {}
    for f in (0.7, 1.3):
        wa = 2.0 * math.pi * gs.accel_filter_hz
        v = gs.vertical_accel
        m = loops.margins_fr(loops.pid_fr(v.kp, v.ki, 0.0, 1.0, w) * hover.vertical_gain
                             * loops.actuator_fr(act.scaled(f), w) / (1j * w / wa + 1.0), w)
        vs[f"tau_x{f:g}"] = {"phase_margin_deg": m.phase_margin_deg, "disk_margin": m.disk_margin,
                             "gain_margin_db": _fin(m.gain_margin_db), "crossover_hz": m.crossover_radps / (2 * math.pi)}
    reports["vertical_accel"] = _report("vertical_accel", gs.vertical_accel, *objs["vertical_accel"], w,
                                        40.0 / gs.vertical_accel.ki, vs)
    return TuneResult(gains=gs, loops=reports, hover=hover, coast=coast, spec=spec,
                      servo_limit_hz=1.0 / (2.0 * math.pi * vehicle.servo.time_constant_s), linear=objs,
                      zero_g=zero_g)
