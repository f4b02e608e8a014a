"""zgtool's Python face: one function per command, each returning a result object with
``to_dict()`` and ``to_pandas()``. ``import zgtool`` exposes these names (lazily, so importing
the package loads nothing heavy and sets no matplotlib backend).

Every function takes the vehicle as a loaded ``Vehicle``, a path to a vehicle TOML, or ``None``
for the built-in reference vehicle (SPEC 3). Errors are ``zgtool.errors.ZgtoolError`` naming
the file, field, row or parameter; nothing here prints or exits.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from zgtool.diagnosis.select import DETECTION_DELTA_BIC, DiagnoseResult, Diagnoser
from zgtool.io import read_log
from zgtool.io.flightlog import FlightLog
from zgtool.report.assess import FlightAssessment, assess_log, load_flight
from zgtool.report.microgravity import DEFAULT_LOWPASS_HZ
from zgtool.report.result import ReportResult, build_report
from zgtool.sim.campaign import MonteCarloResult, monte_carlo_result
from zgtool.sim.montecarlo import load_dispersions
from zgtool.sim.run import MissionResult, fly
from zgtool.sim.simulator import SimConfig
from zgtool.sizing.sweep import SizingReport, size as _size
from zgtool.sysid.servo import ServoIdentifier, identify_servo as _identify_servo, load_servo_data
from zgtool.sysid.thrust import ThrustIdentification, identify_thrust as _identify_thrust
from zgtool.tuning.defaults import resolve_gains
from zgtool.vehicle import Vehicle, load_vehicle

if TYPE_CHECKING:   # python-control loads only when tuning
    from zgtool.tuning.tune import TuneResult, TuneSpec

VehicleLike = Vehicle | str | Path | None


def _vehicle(vehicle: VehicleLike) -> Vehicle:
    return vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)


def _log(log: FlightLog | str | Path) -> FlightLog:
    return log if isinstance(log, FlightLog) else read_log(log)


def size(vehicle: VehicleLike = None, *, sweep: str | None = None, step_s: float = 0.01) -> SizingReport:
    """The seed's bang-coast-bang sizing of ``vehicle`` (``zgtool size``).

    Parameters
    ----------
    vehicle : Vehicle, path or None
        The vehicle; ``None`` is the built-in reference vehicle.
    sweep : str, optional
        A trade study ``SECTION.FIELD=LO:HI:N``, e.g. ``"airframe.mass_kg=5:25:21"``.
    step_s : float
        Integration step of the 1-D trajectory (s).

    Returns
    -------
    SizingReport
        ``.result`` (microgravity time, boost end, brake start, apex) and ``.sweep``.

    Examples
    --------
    >>> import zgtool
    >>> round(zgtool.size().result.microgravity_time_s, 2)
    6.45
    """
    return _size(_vehicle(vehicle), sweep=sweep, step_s=step_s)


def identify_thrust(stand: str | Path, *, vehicle: VehicleLike = None, **read_options) -> ThrustIdentification:
    """Fit and invert a static thrust curve from a stand file (``zgtool sysid thrust``).

    Parameters
    ----------
    stand : path
        The stand table (SPEC 3 columns, or any table with ``read_options`` naming its columns).
    vehicle : Vehicle, path or None
        Used for the vehicle figures (hover command, thrust-to-weight).
    **read_options
        Column and unit options of ``zgtool.sysid.stand_io.read_stand``.

    Returns
    -------
    ThrustIdentification
        ``.fit`` (a ``ThrustCurveFit``: model, rmse_n, invertible_range_us), ``.inverse()``.

    Examples
    --------
    >>> import zgtool  # doctest: +SKIP
    >>> zgtool.identify_thrust("data/reference/thrust_stand.csv").fit.model  # doctest: +SKIP
    'bem_momentum'
    """
    return _identify_thrust(stand, vehicle=_vehicle(vehicle), **read_options)


def identify_servo(sweep: str | Path, *, fit_delay: bool = False, bootstrap: int = 0, seed: int = 0,
                   vehicle: VehicleLike = None, **read_options) -> ServoIdentifier:
    """Gain, time constant and backlash of a pitch servo from a sweep (``zgtool sysid servo``).

    Parameters
    ----------
    sweep : path
        A sweep CSV (``t_s, command_us, position_us``) or a flight log (``rotor=N``).
    fit_delay : bool
        Also fit a pure delay.
    bootstrap : int
        Block-bootstrap replicates for the intervals (0: Newey-West standard errors).
    seed : int
        Seed of the bootstrap's generator.
    vehicle : Vehicle, path or None
        Its servo neutral is where the offset is quoted.
    **read_options
        Options of ``zgtool.sysid.servo.load_servo_data`` (``rotor``, columns, scales, window).

    Returns
    -------
    ServoIdentifier
        Fitted; ``.result_`` is the ``ServoFit`` (time_constant_s, deadband_us, gain, fit_nrmse).
    """
    import numpy as np

    data = load_servo_data(sweep, **read_options)
    return _identify_servo(data, fit_delay=fit_delay, bootstrap=bootstrap, rng=np.random.default_rng(seed),
                           preferred_center_us=_vehicle(vehicle).servo.neutral_us)


def tune(vehicle: VehicleLike = None, spec: TuneSpec | None = None) -> TuneResult:
    """Cascaded PID gains on the linearized model (``zgtool tune``).

    Parameters
    ----------
    vehicle : Vehicle, path or None
        The vehicle to tune.
    spec : TuneSpec, optional
        Crossovers and margins wanted (default: the team's specification).

    Returns
    -------
    TuneResult
        ``.gains`` (what ``simulate`` flies), per-loop margins and crossovers.

    Examples
    --------
    >>> import zgtool
    >>> r = zgtool.tune()
    >>> 2.0 < r.loops["roll_rate"].crossover_hz < 2.3   # doctest: +SKIP
    True
    """
    from zgtool.tuning.tune import tune as _tune

    return _tune(_vehicle(vehicle), spec)


def simulate(vehicle: VehicleLike = None, *, config: SimConfig | None = None, gains: str | Path | None = None,
             seed: int = 0, truth: VehicleLike = None) -> MissionResult:
    """Fly the microgravity mission in the 6-DOF simulator (``zgtool simulate``).

    Parameters
    ----------
    vehicle : Vehicle, path or None
        What the flight computer believes (and, without ``truth``, what flies).
    config : SimConfig, optional
        Step, integrator, faults, noise, wind.
    gains : path, optional
        A ``zgtool tune`` JSON; default: what ``tune`` gives for the vehicle.
    seed : int
        Seed of the sensor-noise and gust generator.
    truth : Vehicle, path or None
        What the plant flies when it differs from what the flight computer knows.

    Returns
    -------
    MissionResult
        ``.score`` / ``.score_true`` (microgravity), ``.outcome`` (log, events, faults),
        ``.to_pandas()`` (the flight as a table), ``.to_dict(vehicle)`` (the summary JSON).

    Examples
    --------
    >>> import zgtool
    >>> r = zgtool.simulate(seed=0)                 # doctest: +SKIP
    >>> r.outcome.exit_status                       # doctest: +SKIP
    'completed'
    """
    veh = _vehicle(vehicle)
    return fly(veh, resolve_gains(veh, None if gains is None else Path(gains)), config or SimConfig(), seed,
               truth=None if truth is None else _vehicle(truth))


#: ``zgtool.fly`` is ``simulate``: the simulator's own word for one mission.
fly_mission = simulate


def monte_carlo(vehicle: VehicleLike = None, n: int = 100, *, seed: int = 0, config: SimConfig | None = None,
                dispersions: str | Path | None = None, random_faults: bool = False,
                workers: int | None = None, engine: str = "local", scheduler: str | None = None) -> MonteCarloResult:
    """N dispersed missions (``zgtool simulate --monte-carlo N``).

    Parameters
    ----------
    vehicle : Vehicle, path or None
        The nominal vehicle.
    n : int
        Number of runs.
    seed : int
        Run i uses the i-th child of ``SeedSequence(seed)``: results do not depend on ``workers``.
    config : SimConfig, optional
        The nominal configuration every run starts from.
    dispersions : path, optional
        A dispersion TOML (default: the shipped one).
    random_faults : bool
        One random servo fault per run.
    workers : int, optional
        Processes on this machine, or the local Dask cluster's (default: every core).
    engine : str
        ``"local"`` (processes on this machine) or ``"dask"`` (dask.distributed; needs
        ``pip install 'zgtool[dask]'``). The table is the same on either.
    scheduler : str, optional
        With ``engine="dask"``: a running scheduler's address (``tcp://host:8786``); default: a
        LocalCluster started for the campaign and closed after it.

    Returns
    -------
    MonteCarloResult
        ``.runs`` (one row per run), ``.summary``, ``to_pandas()``, ``to_dict()``.
    """
    veh = _vehicle(vehicle)
    return monte_carlo_result(veh, resolve_gains(veh), config or SimConfig(), n, seed, load_dispersions(dispersions),
                              random_faults=random_faults, workers=workers, engine=engine, scheduler=scheduler)


def assess(log: FlightLog | str | Path, vehicle: VehicleLike = None, *, threshold_g: float | None = None,
           lowpass_hz: float = DEFAULT_LOWPASS_HZ, required_s: float | None = None, **options) -> FlightAssessment:
    """The microgravity quality of one flight (``zgtool report LOG``).

    Parameters
    ----------
    log : FlightLog or path
        A flight (SPEC 4.1 CSV, PX4 ULog, a foreign accelerometer table, or a FlightLog in memory).
    vehicle : Vehicle, path or None
        Gives the default threshold, required duration and the IMU's noise density.
    threshold_g, lowpass_hz, required_s
        As the command's options (``lowpass_hz=0``: no filter).
    **options
        Reading a foreign table: ``time_col``, ``acc_cols`` (names or numbers from 1),
        ``acc_unit`` (``mps2``, ``g``, ``mg``), ``time_unit``; scoring: ``max_gap_s``,
        ``start_s``, ``end_s``.

    Returns
    -------
    FlightAssessment
        ``.score`` (longest window, windows, best level held for the required time, verdicts);
        ``.plot()`` the level against time.

    Examples
    --------
    >>> import zgtool
    >>> a = zgtool.assess("data/freefall/phone_drop_fall_1.csv", acc_cols="2,3,4", acc_unit="mps2",
    ...                   threshold_g=0.2, lowpass_hz=0, required_s=0.5)   # doctest: +SKIP
    >>> round(a.score.longest_window_s, 2)                                 # doctest: +SKIP
    0.61
    """
    read = {k: options.pop(k) for k in ("time_col", "acc_cols", "acc_unit", "time_unit") if k in options}
    flight = log if isinstance(log, FlightLog) else load_flight(log, **read)
    return assess_log(flight, _vehicle(vehicle), threshold_g=threshold_g, lowpass_hz=lowpass_hz,
                      required_s=required_s, **options)


def compare(logs: Sequence[str | Path], vehicle: VehicleLike = None, **options) -> ReportResult:
    """Score several flights with the same options and compare them (``zgtool report A B ...``)."""
    return build_report(list(logs), vehicle=_vehicle(vehicle), **options)


def diagnose(logs: FlightLog | str | Path | Sequence[FlightLog | str | Path], vehicle: VehicleLike = None, *,
             threshold_delta_bic: float = DETECTION_DELTA_BIC,
             wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> DiagnoseResult:
    """Name, fit and check the effect the model is missing (``zgtool diagnose``).

    Parameters
    ----------
    logs : FlightLog, path, or a list of them
        Fitted on the first; with more, the gap is measured on the second (held out).
    vehicle : Vehicle, path or None
        The model the flights are compared with.
    threshold_delta_bic : float
        Information an effect must add to be named (default: calibrated).
    wind_ned_mps : (N, E, D) m/s
        The mean wind of the flight, as measured on the field (lateral drag needs it).

    Returns
    -------
    DiagnoseResult
        ``.effect`` (a SPEC 5 name or ``"none"``), parameters, gap before/after, ranking.
    """
    items = [logs] if isinstance(logs, FlightLog | str | Path) else list(logs)
    return Diagnoser(_vehicle(vehicle), threshold_delta_bic, wind_ned_mps=wind_ned_mps).fit(
        [_log(x) for x in items]).result_
