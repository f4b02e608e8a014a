"""zgtool: flight-test analysis and system identification for microgravity quadrotors.

The Python face (``zgtool.api``)::

    import zgtool
    vehicle = zgtool.load_vehicle()              # the built-in reference vehicle
    mission = zgtool.simulate(vehicle, seed=0)   # fly the bang-coast-bang mission
    quality = zgtool.assess(mission.log)         # score it as `zgtool report` does
    gains = zgtool.tune(vehicle).gains

Names load on first use (PEP 562 module ``__getattr__``), so ``import zgtool`` is cheap, and
nothing sets a matplotlib backend.
"""

from zgtool.version import __version__

#: public name -> module that defines it
_FACE = {
    # commands
    "load_vehicle": "zgtool.vehicle", "read_log": "zgtool.io", "write_log": "zgtool.io",
    "size": "zgtool.api", "identify_servo": "zgtool.api", "identify_thrust": "zgtool.api",
    "tune": "zgtool.api", "simulate": "zgtool.api", "fly": "zgtool.api", "monte_carlo": "zgtool.api",
    "assess": "zgtool.api", "compare": "zgtool.api", "diagnose": "zgtool.api",
    # configuration and result types
    "Vehicle": "zgtool.vehicle", "FlightLog": "zgtool.io.flightlog", "SimConfig": "zgtool.sim.simulator",
    "FaultSpec": "zgtool.sim.actuators", "TuneSpec": "zgtool.tuning.tune", "GainSet": "zgtool.control.gains",
    "SizingReport": "zgtool.sizing.sweep", "ThrustIdentification": "zgtool.sysid.thrust",
    "ThrustCurveFit": "zgtool.models.thrust_curve", "ServoIdentifier": "zgtool.sysid.servo",
    "ServoFit": "zgtool.sysid.servo", "TuneResult": "zgtool.tuning.tune", "MissionResult": "zgtool.sim.run",
    "MonteCarloResult": "zgtool.sim.campaign", "FlightAssessment": "zgtool.report.assess",
    "ReportResult": "zgtool.report.result", "DiagnoseResult": "zgtool.diagnosis.select",
    "ZgtoolError": "zgtool.errors",
}
_ALIASES = {"fly": "fly_mission"}

__all__ = ["__version__", *_FACE]


def __getattr__(name: str):
    module = _FACE.get(name)
    if module is None:
        raise AttributeError(f"module 'zgtool' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), _ALIASES.get(name, name))
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
