"""The compiled closed loop (zgtool.sim.kernel) against its readable Python reference
(zgtool.sim.simulator.simulate_mission_python): whole missions, every logged channel to 1e-9,
every event, fault, geofence event and end state identical. Both draw the sensors' noise from
the same numpy Generators in the same order, so a seed must fly the same mission in both; a
difference anywhere (a parameter copied wrong, a branch mirrored wrong, a sum in another order)
shows as a channel that departs, usually by a whole PWM microsecond."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from zgtool.sim.actuators import FaultSpec
from zgtool.sim.simulator import SimConfig, simulate_mission
from zgtool.tuning.defaults import resolve_gains

#: Channels agree to this (the issue's bar); in practice they agree to the last bit.
CHANNEL_ATOL = 1e-9


def _both(vehicle, config: SimConfig, seed: int = 0, truth=None):
    gains = resolve_gains(vehicle)
    return tuple(simulate_mission(vehicle, gains, config, np.random.default_rng(seed), truth=truth, engine=e)
                 for e in ("compiled", "python"))


def assert_same_mission(compiled, python) -> None:
    assert compiled.exit_status == python.exit_status
    assert compiled.events == python.events
    assert compiled.faults == python.faults
    assert compiled.geofence_events == python.geofence_events
    assert (compiled.motors_cut, compiled.apex_after_cut, compiled.ended) == \
        (python.motors_cut, python.apex_after_cut, python.ended)
    a, b = compiled.log, python.log
    assert a.t_s.shape == b.t_s.shape
    np.testing.assert_array_equal(a.t_s, b.t_s)
    assert sorted(a.channels) == sorted(b.channels)
    for name in b.channels:
        np.testing.assert_allclose(a[name], b[name], rtol=0.0, atol=CHANNEL_ATOL, err_msg=name)
    assert list(a.mode) == list(b.mode)


def test_reference_mission_is_the_same_in_both_engines(reference_vehicle):
    compiled, python = _both(reference_vehicle, SimConfig())
    assert compiled.exit_status == "completed"
    assert_same_mission(compiled, python)


def test_a_faulted_mission_with_wind_and_gusts_is_the_same(reference_vehicle):
    # a stuck servo in the coast (entered near 10.6 s, after the hover's 2 s of wind estimate):
    # the detector flags it, the mission aborts and re-centres in wind
    cfg = SimConfig(faults=(FaultSpec(2, "stuck", 12.0),), wind_ned_mps=(1.5, -1.0, 0.0), gust_sigma_mps=0.3,
                    max_time_s=30.0)
    compiled, python = _both(reference_vehicle, cfg, seed=3)
    assert any(f.detected_s is not None for f in compiled.faults)
    assert_same_mission(compiled, python)


def test_a_windy_mission_hovers_drifts_and_brakes_the_same(reference_vehicle):
    # 2 m/s of wind: the hover's estimate, the boost's drift capped by the cone, the coast's
    # early braking where the drift would leave the cone (FlightComputer._drift_leaves_cone)
    cfg = SimConfig(wind_ned_mps=(-1.2, 1.6, 0.0), gust_sigma_mps=0.3, max_time_s=40.0)
    compiled, python = _both(reference_vehicle, cfg, seed=5)
    pos = np.hypot(python.log["pos_n_m"], python.log["pos_e_m"])
    assert pos.max() > 5.0          # it drifted with the air (the calm mission stays within 1 m)
    assert_same_mission(compiled, python)


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["1:runaway@7.6", "3:slow@8", "4:loss@8.5"])
def test_each_fault_kind_is_the_same(reference_vehicle, fault):
    from zgtool.sim.actuators import parse_fault

    compiled, python = _both(reference_vehicle, SimConfig(faults=(parse_fault(fault),), max_time_s=30.0), seed=1)
    assert_same_mission(compiled, python)


@pytest.mark.slow
def test_plant_effects_delay_and_the_other_branches_are_the_same(reference_vehicle):
    # the plant flies effects the flight computer does not know (delay queue, deadband, lag,
    # ground effect, inflow, droop, bias), integrated with BS3, fractional-us commands
    effects = {"actuator_delay": {"delay_s": 0.012}, "servo_deadband": {"deadband_us": 9.0},
               "servo_lag": {"time_constant_s": 0.09}, "ground_effect": {"strength": 1.0},
               "rotor_inflow": {"climb_slope_n_per_mps": 0.5, "vortex_ring_loss": 0.1},
               "rotor_speed_droop": {"fraction_per_kj": 1e-3},
               "accel_bias": {"bias_x_mps2": 0.02, "bias_y_mps2": -0.01, "bias_z_mps2": 0.05}}
    truth = dataclasses.replace(reference_vehicle, effects=effects)
    cfg = SimConfig(integrator="bs3", pwm_quantization=False, max_time_s=30.0)
    assert_same_mission(*_both(reference_vehicle, cfg, seed=2, truth=truth))


@pytest.mark.slow
def test_imu_only_fixed_pitch_and_noise_free_missions_are_the_same(reference_vehicle):
    imu_only = dataclasses.replace(reference_vehicle, payload_accelerometer=None)
    assert_same_mission(*_both(imu_only, SimConfig(max_time_s=30.0), seed=4))
    assert_same_mission(*_both(reference_vehicle, SimConfig(fixed_pitch=True, max_time_s=20.0), seed=5))
    assert_same_mission(*_both(reference_vehicle, SimConfig(sensor_noise=False, max_time_s=20.0)))


@pytest.mark.slow
def test_a_geofence_termination_is_the_same(reference_vehicle):
    # a wind the vehicle cannot hold against: it drifts out of the nominal cone and the critical
    # volume, the flight computer cuts the motors and the vehicle falls
    cfg = SimConfig(wind_ned_mps=(9.0, 0.0, 0.0), gust_sigma_mps=1.0, max_time_s=40.0)
    compiled, python = _both(reference_vehicle, cfg, seed=6)
    assert compiled.geofence_events
    assert_same_mission(compiled, python)


def test_the_compiled_engine_is_the_default_and_engines_are_checked(reference_vehicle):
    from zgtool.errors import ParameterError

    with pytest.raises(ParameterError, match="engine"):
        simulate_mission(reference_vehicle, resolve_gains(reference_vehicle), SimConfig(max_time_s=1.0),
                         engine="fortran")
    import inspect

    assert inspect.signature(simulate_mission).parameters["engine"].default == "compiled"



def _step_kernel_sources():
    """(file, function) of every function decorated ``@step_kernel`` in zgtool."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "zgtool"
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef) and any(
                    isinstance(d, ast.Name) and d.id == "step_kernel" for d in node.decorator_list):
                yield path.name, node


def test_no_step_kernel_returns_one_of_its_arrays():
    # zgtool.jit's rule: compiled without numba's runtime, a step kernel that returned an array
    # would hand a counting caller a reference it never took (the caller frees the array once too
    # often). A step kernel allocates nothing, so the only arrays it could return are its
    # arguments or views of them: no return may name an array argument or slice one.
    import ast

    found, offending = 0, []
    for name, fn in _step_kernel_sources():
        found += 1
        # the arguments it indexes are its arrays
        params = {a.arg for a in fn.args.args} & {n.value.id for n in ast.walk(fn) if isinstance(n, ast.Subscript)
                                                  and isinstance(n.value, ast.Name)}
        for node in ast.walk(fn):
            if isinstance(node, ast.Return) and node.value is not None:
                values = node.value.elts if isinstance(node.value, ast.Tuple) else [node.value]
                for v in values:
                    if (isinstance(v, ast.Name) and v.id in params) or (
                            isinstance(v, ast.Subscript) and isinstance(v.slice, ast.Slice)):
                        offending.append(f"{name}:{fn.name} line {node.lineno}")
    assert found > 40   # the loop, the flight computer, the plant
    assert offending == []


def test_no_compiled_step_kernel_returns_an_array(reference_vehicle):
    # The same rule on the types numba inferred, for every step kernel compiled in this process
    # (a fresh checkout compiles them all on its first mission; from numba's cache only the
    # loop's entry is loaded, and the check has nothing to see).
    import gc

    from numba.core import types
    from numba.core.registry import CPUDispatcher

    simulate_mission(reference_vehicle, resolve_gains(reference_vehicle), SimConfig(max_time_s=2.0))

    def holds_array(t) -> bool:
        if isinstance(t, types.Array):
            return True
        return isinstance(t, types.BaseTuple) and any(holds_array(e) for e in t.types)

    kernels = [d for d in gc.get_objects() if isinstance(d, CPUDispatcher) and d.targetoptions.get("_nrt") is False]
    returning = [(d.py_func.__qualname__, str(c.signature.return_type)) for d in kernels
                 for c in d.overloads.values() if holds_array(c.signature.return_type)]
    assert returning == []
