"""Servo fault detector: no false alarms on healthy servos, detection delays within derived bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import erfc

from zgtool.errors import ZgtoolError
from zgtool.safety.fault_detector import (FaultEvent, ServoFaultDetector, ServoModel, default_threshold_us,
                                          noise_sigma_us)

DT = 1.0 / 250.0
TAU, DB = 0.075, 5.0        # the reference vehicle's servo (seed: tau = 0.075 s, 5 us dead band)
NEUTRAL, END_US = 1500.0, 1900.0
SIGMA = 0.5                 # read-back noise of the synthetic servos, us (the bench's is 0.30)
PERSIST_S = 0.02
N_PERSIST = 5               # ceil(0.02 s / 0.004 s)


def _simulate(cmd, rng, sigma=SIGMA, fault=None, k_fault=None, rotor=0):
    """Measured positions (N, 4) of four servos driven by cmd (N, 4), position[k] after command[k].

    fault: None, "stuck" (frozen from k_fault), "runaway" (driven to the end stop from k_fault while
    the command stays) or "slow" (time constant x5 from k_fault), on one rotor.
    """
    plant = ServoModel(TAU, DB, cmd[0])
    slow = None
    pos = np.empty_like(cmd)
    for k, c in enumerate(cmd.tolist()):
        if fault is not None and k >= k_fault:
            if fault == "runaway":
                c[rotor] = END_US
            elif fault == "slow" and slow is None:
                slow = ServoModel(5 * TAU, DB, [plant.position[rotor]])
                slow.play = [plant.play[rotor]]
        frozen = plant.position[rotor]
        plant.step(c, DT)
        if fault == "stuck" and k >= k_fault:
            plant.position[rotor] = frozen
        if slow is not None:
            plant.position[rotor] = slow.step([c[rotor]], DT)[0]
        pos[k] = plant.position
    return pos + rng.normal(0.0, sigma, pos.shape)


def _random_commands(n, rng):
    """Piecewise-constant commands over the whole servo range, a new level every 0.1-1 s."""
    cmd = np.empty((n, 4))
    for i in range(4):
        k = 0
        while k < n:
            hold = int(rng.uniform(0.1, 1.0) / DT)
            cmd[k:k + hold, i] = rng.uniform(1100.0, 1900.0)
            k += hold
    cmd[0] = NEUTRAL
    return cmd


def _detector(threshold=None, persistence_s=PERSIST_S):
    theta = default_threshold_us(DB, SIGMA) if threshold is None else threshold
    return ServoFaultDetector(TAU, DB, theta, persistence_s, DT)


def test_no_false_alarm_on_a_long_noisy_healthy_run(rng):
    # 5 minutes at 250 Hz, full-range steps. Threshold 2.5 + 5 sigma = 5 us. Once the first move
    # has aligned the play states, the residual is the read-back noise alone, so a sample exceeds
    # the threshold with P(|n| > 10 sigma) ~ 1e-23; over 3e5 x 4 samples nothing may trip.
    n = int(300 / DT)
    t = np.arange(n) * DT
    cmd = _random_commands(n, rng)
    pos = _simulate(cmd, rng)
    det = _detector()
    assert det.run(t, cmd, pos) == []
    # The residual must be that noise and nothing else: its 3-sigma exceedance rate is
    # erfc(3/sqrt 2) = 0.0027, within 5 binomial standard deviations.
    res = det.residuals_us_[int(2.0 / DT):]  # after the first level change of every rotor (<= 1 s)
    p = erfc(3 / math.sqrt(2))
    rate = np.mean(res > 3 * SIGMA)
    assert abs(rate - p) < 5 * math.sqrt(p * (1 - p) / res.size)


def test_persistence_is_what_stops_noise_from_tripping_a_tight_threshold(rng):
    # Threshold at 3 sigma: single samples exceed it at 0.27 %, so without persistence a flag
    # comes within a second; 5 consecutive ones happen at 0.0027^5 = 1.4e-13 per sample (white
    # noise), i.e. never in 3e5 samples.
    n = int(300 / DT)
    t = np.arange(n) * DT
    cmd = _random_commands(n, rng)
    pos = _simulate(cmd, rng)
    assert _detector(3 * SIGMA, persistence_s=PERSIST_S).run(t, cmd, pos) == []
    single = _detector(3 * SIGMA, persistence_s=0.0).run(t, cmd, pos)
    assert len(single) == 4


def _bounds(r_clean, theta, n_persist, margin):
    """First possible and last possible detection index for a noise within +-margin of r_clean."""
    def first(level, strict):
        above = r_clean > level if strict else r_clean >= level
        for j in range(len(r_clean) - n_persist + 1):
            if above[j:j + n_persist].all():
                return j + n_persist - 1
        return None
    return first(theta - margin, True), first(theta + margin, False)


def _scenario(fault, rng, step_us=40.0, rotor=2):
    n, k_f = int(3.0 / DT), int(2.0 / DT)
    t = np.arange(n) * DT
    cmd = np.full((n, 4), NEUTRAL)
    if fault != "runaway":
        cmd[k_f:, rotor] += step_us  # the command moves; the faulty servo fails to follow it
    pos = _simulate(cmd, rng, fault=fault, k_fault=k_f, rotor=rotor)
    return t, cmd, pos, k_f


@pytest.mark.parametrize("fault", ["stuck", "runaway", "slow"])
def test_detection_delay_within_the_derived_bound(fault, rng):
    t, cmd, pos, k_f = _scenario(fault, rng)
    theta = default_threshold_us(DB, SIGMA)
    det = _detector()
    events = det.run(t, cmd, pos)
    assert [e.rotor for e in events] == [3]
    # Noise-free residual after the fault (j = 0 at the fault sample, position[k] after command[k]),
    # a = exp(-dt/tau). The model started from position[0] = 1500 + n0, so it sits at 1500 + n0.
    n0 = pos[0, 2] - NEUTRAL
    j = np.arange(len(t) - k_f) + 1.0
    a, a5 = math.exp(-DT / TAU), math.exp(-DT / (5 * TAU))
    hb = DB / 2
    if fault == "stuck":      # model moves to 1500 + B, B = step - hb; the servo stays at 1500
        b = 40.0 - hb
        r_clean = b - (b - n0) * a ** j
    elif fault == "runaway":  # servo goes to the end stop (less half the play); the model stays
        r_clean = (END_US - NEUTRAL - hb) * (1 - a ** j) - n0
    else:                     # both move to 1500 + B, the servo five times slower
        b = 40.0 - hb
        r_clean = b * a5 ** j - (b - n0) * a ** j
    lo, hi = _bounds(np.abs(r_clean), theta, N_PERSIST, 5 * SIGMA)  # |noise| < 5 sigma: P > 1 - 1e-4 here
    delay = round((events[0].detected_s - t[k_f]) / DT)
    assert lo <= delay <= hi
    assert events[0].detected_s - events[0].first_exceed_s == pytest.approx((N_PERSIST - 1) * DT, abs=1e-9)
    if fault == "stuck":
        # Continuous-time form of the bound: the lag reaches theta + 5 sigma of B after
        # -tau ln(1 - (theta + 5 sigma)/B), then the persistence.
        t_cross = -TAU * math.log(1 - (theta + 5 * SIGMA + abs(n0)) / (40.0 - hb))
        assert events[0].detected_s - t[k_f] <= t_cross + PERSIST_S + DT
        assert events[0].peak_residual_us == pytest.approx(40.0 - hb, abs=5 * SIGMA)


def test_step_interface_matches_replay(rng):
    t, cmd, pos, _ = _scenario("stuck", rng)
    det = _detector()
    flags = [det.step(c, p) for c, p in zip(cmd.tolist(), pos.tolist())]
    replay = _detector().run(t, cmd, pos)
    assert det.events == replay
    k = int(round(replay[0].detected_s / DT))
    assert flags[k - 1] == (False,) * 4 and flags[k] == (False, False, True, False) and flags[-1][2]


def test_one_sample_timing_offset_is_measurable(rng):
    # The convention matters: analysing position[k]-after-command[k] data as if delayed by one
    # sample adds c |u - y| (c = 1 - e^(-dt/tau) = 5.2 %) of the tracking error to the residual.
    t, cmd, pos, _ = _scenario(None, rng, step_us=300.0)
    right = ServoFaultDetector(TAU, DB, 5.0, PERSIST_S, DT, sample_delay=0)
    wrong = ServoFaultDetector(TAU, DB, 5.0, PERSIST_S, DT, sample_delay=1)
    right.run(t, cmd, pos)
    wrong.run(t, cmd, pos)
    c = 1 - math.exp(-DT / TAU)
    assert right.residuals_us_.max() < 5 * SIGMA + SIGMA
    assert wrong.residuals_us_[:, 2].max() == pytest.approx(c * (300.0 - DB / 2), abs=5 * SIGMA)


def test_no_false_alarm_on_the_real_bench_sweeps(shared_dir, reference_vehicle):
    # The reference servo swept 0.1-12 Hz at +-20 and +-120 us (500 Hz). The vehicle's model with
    # the default threshold (deadband/2 + 5 sigma, sigma measured from the sweep) must stay quiet.
    for name in ("servo_sweep_small.csv", "servo_sweep_large.csv"):
        data = np.genfromtxt(shared_dir / "reference" / name, delimiter=",", names=True)
        sigma = noise_sigma_us(data["position_us"])
        assert 0.2 < sigma < 0.5  # what the bench's quiet first second shows (diff std / sqrt 2 = 0.30)
        det = ServoFaultDetector.from_vehicle(reference_vehicle, 0.002, sigma)
        t = data["t_s"]
        cmd = np.repeat(data["command_us"][:, None], 4, axis=1)
        pos = np.repeat(data["position_us"][:, None], 4, axis=1)
        assert det.run(t, cmd, pos) == []
        assert det.residuals_us_.max() < det.threshold_us
        # The bench samples position[k] after command[k] (sample_delay 0): the model fits it
        # better that way than one sample later.
        late = ServoFaultDetector.from_vehicle(reference_vehicle, 0.002, sigma, sample_delay=1)
        late.run(t, cmd, pos)
        assert np.sqrt(np.mean(det.residuals_us_ ** 2)) < np.sqrt(np.mean(late.residuals_us_ ** 2))


def test_noise_sigma_estimate(rng):
    t = np.arange(20000) * 0.002
    clean = 1500 + 100 * np.sin(2 * np.pi * 1.0 * t)
    est = noise_sigma_us(clean + rng.normal(0, 0.7, t.size))
    # MAD-based sigma from 2e4 samples: relative standard error ~ 1.7/sqrt(n) = 1.2 %.
    assert est == pytest.approx(0.7, rel=0.05)


def test_refuses_bad_logs_and_parameters():
    det = _detector()
    t = np.array([0.0, 0.004, 0.004])
    with pytest.raises(ZgtoolError, match="row 2"):
        det.run(t, np.zeros((3, 4)), np.zeros((3, 4)))
    with pytest.raises(ZgtoolError, match="shape"):
        det.run(np.arange(3.0), np.zeros((3, 3)), np.zeros((3, 4)))
    with pytest.raises(ZgtoolError, match="threshold_us"):
        ServoFaultDetector(TAU, DB, 0.0, 0.02, DT)
    ev = FaultEvent(2, 1.5, 1.48, 30.0)
    assert ev.to_dict() == {"rotor": 2, "detected_s": 1.5, "first_exceed_s": 1.48, "peak_residual_us": 30.0}


def _tolerant(sigma=SIGMA):
    """The flight computer's detector (from_vehicle's tolerances) on the synthetic servo."""
    from zgtool.safety.fault_detector import DEADBAND_TOLERANCE, TAU_TOLERANCE

    theta = default_threshold_us(DB * (1.0 + DEADBAND_TOLERANCE), sigma)
    return ServoFaultDetector(TAU, DB, theta, PERSIST_S, DT, tau_tolerance=TAU_TOLERANCE, skew_tolerance=True)


def _healthy(cmd, tau, db, late, rng, sigma=SIGMA):
    """Positions of four healthy servos of lag tau and band db, each command one sample late if ``late``."""
    servo = ServoModel(tau, db, cmd[0])
    pos = np.empty_like(cmd)
    for k in range(len(cmd)):
        pos[k] = servo.step(cmd[max(k - 1, 0)] if late else cmd[k], DT)
    return pos + rng.normal(0.0, sigma, pos.shape)


@pytest.mark.parametrize("tau, db, late", [(0.7 * TAU, DB, False), (1.3 * TAU, DB, False), (TAU, DB, True),
                                           (1.3 * TAU, DB, True), (TAU, 3.0 * DB, False)])
def test_a_healthy_servo_off_the_model_within_the_tolerances_is_not_flagged(tau, db, late, rng):
    # 60 s of full-range steps (up to 800 us): the exact model's 5 us threshold flags every one
    # of these healthy servos; the tolerant detector none.
    n = int(60 / DT)
    t = np.arange(n) * DT
    cmd = _random_commands(n, rng)
    pos = _healthy(cmd, tau, db, late, rng)
    assert _detector().run(t, cmd, pos) != []
    assert _tolerant().run(t, cmd, pos) == []


@pytest.mark.parametrize("tau, late", [(0.7 * TAU, True), (1.3 * TAU, True), (1.3 * TAU, False)])
def test_the_bound_covers_the_residual_of_a_mis_modelled_lag(tau, late, rng):
    # Noise-free, same band: R is an exact bound of |y_model - y_true| (the module's recursion),
    # and not a loose one: its peak is within 3x the residual's (it takes the larger of the two
    # gain errors, the 30 % faster servo's 43 % against the slower's 23 %, so a slow one sees ~2x).
    n = int(20 / DT)
    cmd = _random_commands(n, rng)
    pos = _healthy(cmd, tau, DB, late, rng, sigma=0.0)
    det = _tolerant(sigma=0.0)
    bound = np.empty_like(cmd)
    for k in range(n):
        det.step(cmd[k], pos[k])
        bound[k] = det.bound_us
    det2 = _tolerant(sigma=0.0)
    det2.run(np.arange(n) * DT, cmd, pos)
    res = det2.residuals_us_
    assert np.all(res <= bound + 1e-9)
    assert res.max() > bound.max() / 3.0


@pytest.mark.parametrize("fault", ["stuck", "runaway", "slow"])
def test_the_tolerant_detector_still_flags_each_fault(fault, rng):
    # A 40 us step the faulty servo does not follow: the residual leaves the healthy band within
    # a few lag time constants (stuck: 37.5 us against a 10 us threshold plus at most 0.3 x 37.5/e).
    t, cmd, pos, k_f = _scenario(fault, rng)
    events = _tolerant().run(t, cmd, pos)
    assert [e.rotor for e in events] == [3]
    assert events[0].detected_s - t[k_f] < 0.2
