"""How a simulated flight ended, said in numbers and words: the motor cut, the fall, the landing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zgtool.atmosphere import isa_density
from zgtool.constants import G0
from zgtool.sim.actuators import FaultSpec
from zgtool.sim.run import fly
from zgtool.sim.simulator import SimConfig
from zgtool.tuning.defaults import resolve_gains


@pytest.fixture(scope="module")
def vehicle():
    from zgtool.vehicle import load_vehicle

    return load_vehicle()


@pytest.fixture(scope="module")
def stuck(vehicle):
    # Issue 11 item 3: rotor 2 stuck in the boost (1 s in: it starts at 17.4 s, after the hover):
    # abort, then the critical volume is breached
    # and the motors are cut while the vehicle is still climbing fast.
    return fly(vehicle, resolve_gains(vehicle), SimConfig(faults=(FaultSpec(2, "stuck", 18.4),)), seed=0)


def _fall_speed(height_m: float, mass_kg: float, drag_area_m2: float, density: float) -> float:
    """Speed after falling ``height_m`` from rest with quadratic drag (terminal speed v_t):
    v = v_t sqrt(1 - exp(-2 g h / v_t^2)) (e.g. Taylor, Classical Mechanics, 2005, sec. 2.4)."""
    vt2 = mass_kg * G0 / (0.5 * density * drag_area_m2)
    return math.sqrt(vt2 * -math.expm1(-2.0 * G0 * height_m / vt2))


def test_cut_in_the_air_reports_the_fall_and_the_impact(stuck, vehicle):
    d = stuck.to_dict(vehicle)
    o = d["outcome"]
    assert d["exit_status"] == o["status"] == "terminated"
    assert o["reason"] == "servo fault on rotor 2, then critical volume breached"
    cut_event = next(e["t_s"] for e in d["events"] if e["event"].startswith("terminate"))
    # the cut is when the flight computer saw the critical breach, and the summary now says so
    assert o["ended_s"] == cut_event == d["geofence"]["first_critical_breach_s"]
    # cut while climbing: it coasts on up to the logged maximum (measured, 2 cm sigma), then falls
    assert o["apex_after_cut_m"] > o["ended_altitude_m"] + 10.0
    assert o["apex_after_cut_m"] == pytest.approx(d["geofence"]["max_altitude_m"], abs=0.1)
    assert o["fall_height_m"] == pytest.approx(o["apex_after_cut_m"], abs=0.2)    # to the ground (0 m)
    # a fall of h with drag is slower than in vacuum, faster than flat (full planform drag, the
    # most the airframe has) at the density of the fall's mid height
    h, af = o["fall_height_m"], vehicle.airframe
    rho = float(isa_density(h / 2.0))
    flat = _fall_speed(h, af.mass_kg, af.planform_area_m2 * af.drag_coefficient, rho)
    assert flat < o["ground_impact_speed_mps"] < math.sqrt(2.0 * G0 * h)
    # the logged (measured) track agrees where it touched down: position and speed to a few sigma
    log = stuck.log
    i = int(np.searchsorted(log.t_s, o["ground_impact_s"]))
    assert log["pos_n_m"][i] == pytest.approx(o["landing_north_m"], abs=0.1)
    assert log["pos_e_m"][i] == pytest.approx(o["landing_east_m"], abs=0.1)
    speed = math.sqrt(sum(log[f"vel_{a}_mps"][i] ** 2 for a in "ned"))
    assert speed == pytest.approx(o["ground_impact_speed_mps"], abs=0.2)
    assert log["pos_d_m"][i + 1] > -0.2                                         # at the ground


def test_sentence_and_rows_say_it_in_words(stuck):
    from zgtool.cli.simulate import _outcome_rows

    o = stuck.mission_outcome
    text = o.describe()
    for words in ("terminated", "motors cut at 18.97 s", "hit the ground at", f"{o.ground_impact.speed_mps:.1f} m/s",
                  "from the launch point"):
        assert words in text, text
    rows = dict(_outcome_rows(o))
    assert rows["exit status"] == "terminated"
    assert rows["motors cut at"] == f"18.97 s, {o.ended.altitude_m:.1f} m up"
    assert rows["hit the ground at"].endswith(f"{o.ground_impact.speed_mps:.1f} m/s")


def test_completed_mission_ends_hovering_at_the_park_altitude(vehicle):
    res = fly(vehicle, resolve_gains(vehicle), SimConfig(), seed=1)
    d = res.to_dict(vehicle)
    o = d["outcome"]
    assert o["status"] == "completed" and o["reason"] is None
    assert o["ground_impact_s"] is None and o["ground_impact_speed_mps"] is None and o["landing_north_m"] is None
    # the hand-back is the last 'manual' event; the mission logic hands back within 0.5 m of park
    assert o["ended_s"] == [e["t_s"] for e in d["events"]][-1]
    assert o["ended_altitude_m"] == pytest.approx(vehicle.mission.park_altitude_m, abs=0.5)
    assert math.hypot(o["ended_north_m"], o["ended_east_m"]) < vehicle.geofence.radius_m
    assert d["geofence"]["first_critical_breach_s"] is None


def test_the_run_folder_page_states_the_outcome(stuck, vehicle, tmp_path):
    # report.html of a faulted run says how it ended, not only "terminated" (issue 11 item 3).
    import html

    from zgtool.sim.run import write_run

    page = write_run(stuck, vehicle, tmp_path)["html"].read_text()
    assert "<h2>Outcome</h2>" in page
    assert html.escape(stuck.mission_outcome.describe()) in page
    assert "hit the ground" in page
