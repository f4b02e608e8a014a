"""Hostile input (SPEC 5): outputs never over inputs or each other, run folders whole or not at
all, numeric options refused with their bound, printed names escaped, one-line refusals of
malformed TOML/JSON inputs, and generated option values that never give a traceback."""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from zgtool.cli.guards import RunFolder, check_outputs
from zgtool.cli.main import app
from zgtool.cli.options import bounded
from zgtool.errors import ZgtoolError
from zgtool.io.atomic import atomic_dir, write_json
from zgtool.vehicle.load import reference_vehicle_path

REPO = Path(__file__).resolve().parents[1]
runner = CliRunner()


def _run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _vehicle(folder: Path, name: str = "v.toml") -> tuple[Path, Path]:
    """A copy of the reference vehicle beside its own copy of the stand CSV: (toml, stand)."""
    ref = reference_vehicle_path()
    stand = folder / "stand.csv"
    stand.write_bytes((ref.parent / "thrust_stand.csv").read_bytes())
    text = ref.read_text(encoding="utf-8")
    lines = [f'stand_csv = "{stand.name}"' if ln.startswith("stand_csv") else ln for ln in text.splitlines()]
    toml = folder / name
    toml.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return toml, stand


# --- outputs over inputs: every command, every output option, by path and by hard link -------

#: (command before the inputs, the output option, which input it is aimed at)
_CASES = [
    (["vehicle"], "--json", "vehicle"),
    (["vehicle"], "--json", "stand"),
    (["log", "info", "{log}"], "--json", "log"),
    (["log", "convert", "{log}", "{dir}/o.ulg"], "--json", "log"),
    (["log", "convert", "{log}"], "", "log"),                        # OUTPUT argument itself
    (["report", "{log}"], "--json", "log"),
    (["report", "{log}"], "--html", "vehicle"),
    (["report", "{log}"], "--json", "stand"),
    (["sysid", "thrust", "{stand}"], "--json", "stand"),
    (["sysid", "thrust", "{stand}"], "--inverse", "vehicle"),
    (["sysid", "thrust", "{stand}"], "--fit-out", "stand"),
    (["sysid", "thrust", "{png}"], "--plot", "png"),
    (["sysid", "servo", "{log}"], "--json", "vehicle"),
    (["sysid", "servo", "{png}"], "--plot", "png"),
    (["size"], "--json", "vehicle"),
    (["size"], "--profiles", "stand"),
    (["tune", "--no-plots"], "--json", "vehicle"),
    (["diagnose", "{log}"], "--json", "log"),
    (["diagnose", "{log}"], "--write-vehicle", "vehicle"),
    (["diagnose", "{log}"], "--html", "stand"),
    (["simulate", "--out", "{dir}/run"], "--json", "vehicle"),
    (["simulate", "--out", "{dir}/run", "--replay", "{log}"], "--json", "log"),
    (["simulate", "--out", "{dir}/run", "--gains", "{log}"], "--json", "log"),
    (["simulate", "--out", "{dir}/run", "--monte-carlo", "2", "--dispersions", "{log}"], "--json", "log"),
]


@pytest.mark.parametrize("by_link", [False, True], ids=["path", "hardlink"])
@pytest.mark.parametrize("command,option,target", _CASES, ids=[f"{' '.join(c[:2])}-{o or 'OUTPUT'}-{t}"
                                                              for c, o, t in _CASES])
def test_output_over_an_input_is_refused(tmp_path, command, option, target, by_link):
    toml, stand = _vehicle(tmp_path)
    log = tmp_path / "flight.csv"
    log.write_text("t_s,acc_x_mps2\n0,0\n", encoding="utf-8")
    png = tmp_path / "data.png"      # a data file named like a figure: a --plot aimed at it must be refused
    png.write_bytes(stand.read_bytes())
    inputs = {"vehicle": toml, "stand": stand, "log": log, "png": png}
    aim = inputs[target]
    if by_link:
        link = tmp_path / f"link{aim.suffix}"
        os.link(aim, link)
        aim = link
    before = {p: _sha(p) for p in inputs.values()}
    args = [a.format(log=log, stand=stand, png=png, dir=tmp_path) for a in command]
    args += [option, aim] if option else [aim]
    res = _run(*args, "--vehicle", toml)
    assert res.exit_code == 1, res.output
    assert "would overwrite the input" in res.output
    assert {p: _sha(p) for p in inputs.values()} == before


def test_two_outputs_on_one_file_are_refused(tmp_path):
    toml, _ = _vehicle(tmp_path)
    log = tmp_path / "flight.csv"
    log.write_text("t_s\n0\n", encoding="utf-8")
    res = _run("report", log, "--vehicle", toml, "--json", tmp_path / "r.out", "--html", tmp_path / "r.out")
    assert res.exit_code == 1 and "the same file as --json" in res.output
    res = _run("simulate", "--vehicle", toml, "--out", tmp_path / "run", "--json", tmp_path / "run" / "summary.json")
    assert res.exit_code == 1 and "summary.json: the same file as --json" in res.output


def test_symlink_to_an_input_is_refused(tmp_path):
    log = tmp_path / "l.csv"
    log.write_text("t_s\n0\n", encoding="utf-8")
    (tmp_path / "l.json").symlink_to(log)
    res = _run("log", "info", log, "--json", tmp_path / "l.json")
    assert res.exit_code == 1 and "would overwrite the input" in res.output
    assert (tmp_path / "l.json").is_symlink()


def test_run_folder_holding_an_input_is_refused(tmp_path):
    toml, stand = _vehicle(tmp_path)
    res = _run("simulate", "--vehicle", toml, "--out", tmp_path, "--overwrite")
    assert res.exit_code == 1 and "holds the input" in res.output


def test_output_under_a_file_is_refused_in_one_line(tmp_path):
    afile = tmp_path / "f.toml"
    afile.write_text("x = 1\n", encoding="utf-8")
    with pytest.raises(ZgtoolError, match="is a file, not a folder"):
        check_outputs([], [("--json", afile / "x.json")])
    with pytest.raises(ZgtoolError, match="longer than 255 bytes"):
        check_outputs([], [("--json", tmp_path / ("a" * 300 + ".json"))])
    with pytest.raises(ZgtoolError, match="is a file, not a folder"):
        check_outputs([], [], [RunFolder("--out", afile / "sub")])


def test_json_to_stdout_and_to_a_device(tmp_path):
    res = _run("vehicle", "--json", "-")
    assert res.exit_code == 0
    assert json.loads(res.stdout[res.stdout.index("{"):])["airframe"]["mass_kg"] == 9.0
    write_json("/dev/null", {"a": 1})          # written through: the node stays a device
    assert Path("/dev/null").is_char_device()


# --- run folders: whole or not at all -----------------------------------------------------------

def test_atomic_dir_keeps_the_old_folder_on_error_and_swaps_on_success(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "a.txt").write_text("old", encoding="utf-8")
    with pytest.raises(ZgtoolError, match="not empty"):
        with atomic_dir(out):
            pass
    with pytest.raises(RuntimeError):
        with atomic_dir(out, replace=True) as tmp:
            (tmp / "a.txt").write_text("new", encoding="utf-8")
            raise RuntimeError("interrupted")
    assert (out / "a.txt").read_text(encoding="utf-8") == "old"
    with atomic_dir(out, replace=True) as tmp:
        (tmp / "b.txt").write_text("new", encoding="utf-8")
    assert sorted(p.name for p in out.iterdir()) == ["b.txt"]
    assert not list(tmp_path.glob(".run.*.tmp"))


def test_stale_temporary_of_a_dead_process_is_removed(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".run.{int(dead.stdout)}.abcd.tmp"
    stale.mkdir()
    with atomic_dir(tmp_path / "run") as tmp:
        (tmp / "x").write_text("1", encoding="utf-8")
    assert not stale.exists() and (tmp_path / "run" / "x").is_file()


def _simulate(out: Path, seed: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "zgtool", "simulate", "--max-time-s", "1", "--seed", str(seed),
                             "--out", str(out), *extra], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env={**os.environ, "PYTHONPATH": str(REPO)})


def _folder_hashes(out: Path) -> dict[str, str]:
    return {p.name: _sha(p) for p in sorted(out.iterdir())}


@pytest.mark.slow
def test_killed_simulate_leaves_the_old_run_or_the_new_one(tmp_path):
    """kill -9 while the new run folder is being written (after 0..4 of its files): the folder
    is the old run, whole, or the new run, whole; the next run removes the dead temporary."""
    out = tmp_path / "run"
    first, reference = _simulate(out, 0), _simulate(tmp_path / "ref", 1)     # the two cores at once
    assert first.wait() == 0 and reference.wait() == 0
    old = _folder_hashes(out)
    new = _folder_hashes(tmp_path / "ref")
    assert all(old[k] != new[k] for k in ("flight.csv", "summary.json"))
    for files_written in (0, 2, 4):
        proc = _simulate(out, 1, "--overwrite")
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            tmps = list(tmp_path.glob(".run.*.tmp"))
            if tmps and len([p for p in tmps[0].iterdir() if not p.name.startswith(".")]) >= files_written:
                proc.kill()
                break
            time.sleep(0.01)
        assert proc.wait() == -signal.SIGKILL, "the run ended before the kill point"
        now = _folder_hashes(out)
        assert set(now) == set(old)
        assert now == old or all(now[k] == new[k] for k in ("flight.csv", "flight.ulg", "summary.json"))
    assert _simulate(out, 0, "--overwrite").wait() == 0
    assert not list(tmp_path.glob(".run.*.tmp"))


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_simulate_cleans_up(tmp_path, sig, code):
    proc = _simulate(tmp_path / "run", 0, "--max-time-s", "30")
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".run.*.tmp")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(sig)
    assert proc.wait(timeout=60) == code
    assert "Traceback" not in proc.stderr.read().decode()
    assert not list(tmp_path.glob(".run.*.tmp")) and not (tmp_path / "run").exists()


# --- numeric options ----------------------------------------------------------------------------

@pytest.mark.parametrize("args,bound", [
    (["report", "x.csv", "--threshold-g", "inf"], "finite number in (0, 10]"),
    (["report", "x.csv", "--lowpass-hz", "nan"], "finite number in [0.01, 100000]"),
    (["report", "x.csv", "--lowpass-hz", "1e-300"], "[0.01, 100000] (or 0: off)"),
    (["report", "x.csv", "--required-s", "inf"], "(0, 3600]"),
    (["report", "x.csv", "--max-gap-s", "nan"], "(0, 3600]"),
    (["size", "--step-s", "nan"], "[0.0001, 0.1]"),
    (["sysid", "thrust", "x.csv", "--settle-s", "inf"], "[0, 3600]"),
    (["tune", "--rate-overshoot-pct", "nan"], "[0, 100]"),
    (["tune", "--accel-filter-hz", "1e9"], "(0, 10000]"),
    (["tune", "--derivative-cutoff-hz", "0"], "(0, 10000]"),
    (["sysid", "servo", "x.csv", "--seed", "-1", "--bootstrap", "2"], "integer >= 0"),
    (["sysid", "servo", "x.csv", "--bootstrap", "1000000000"], "[0, 100000]"),
    (["sysid", "servo", "x.csv", "--bootstrap", "90000"], "would take about 2.5 h"),
    (["size", "--sweep", "mass_kg=5:25:100000000"], "[0, 10000]"),
    (["diagnose", "x.csv", "--threshold-bic", "nan"], "[0, 1e+06]"),
])
def test_numeric_option_refused_with_its_bound(args, bound):
    res = _run(*args)
    assert res.exit_code == 2, res.output
    assert bound in " ".join(res.output.split())


def test_tune_filter_above_nyquist_refused():
    res = _run("tune", "--accel-filter-hz", "200", "--no-plots")
    assert res.exit_code == 2 and "Nyquist frequency 125 Hz" in " ".join(res.output.split())


@given(value=st.floats(allow_nan=True, allow_infinity=True),
       lo=st.floats(-1e6, 1e6), width=st.floats(1e-3, 1e6), lo_open=st.booleans(), hi_open=st.booleans())
def test_bounded_accepts_exactly_the_finite_values_in_range(value, lo, width, lo_open, hi_open):
    hi = lo + width
    check = bounded(lo, hi, lo_open=lo_open, hi_open=hi_open)
    inside = math.isfinite(value) and (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if inside:
        assert check(value) == value
    else:
        with pytest.raises(typer.BadParameter, match=r"must be"):
            check(value)


_option_value = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                          st.integers(-10 ** 30, 10 ** 30).map(str), st.sampled_from(["", "x", "1e999", "-0"]))


@pytest.mark.slow
@settings(max_examples=25)
@given(option=st.sampled_from(["--threshold-g", "--lowpass-hz", "--required-s"]), value=_option_value)
def test_report_options_never_traceback(tmp_path_factory, option, value):
    log = tmp_path_factory.mktemp("r") / "flat.csv"
    rows = "\n".join(f"{k * 0.01:.2f},0.0,0.0,-9.80665" for k in range(300))
    log.write_text("t_s,acc_x_mps2,acc_y_mps2,acc_z_mps2\n" + rows + "\n", encoding="utf-8")
    res = _run("report", log, option, value)
    assert res.exit_code in (0, 1, 2), res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)


@settings(max_examples=40)
@given(option=st.sampled_from(["--dt-s", "--max-time-s", "--seed", "--monte-carlo", "--fault"]),
       value=_option_value)
def test_simulate_option_parsing_never_tracebacks(tmp_path_factory, option, value):
    """Every generated value is refused at parsing (exit 2) or passes it; the guard then stops the
    run at once (its --json is the vehicle), so no simulation is flown."""
    folder = tmp_path_factory.mktemp("s")
    toml, _ = _vehicle(folder)
    arg = f"1:stuck@{value}" if option == "--fault" else value
    res = _run("simulate", "--vehicle", toml, "--json", toml, option, arg, "--out", folder / "run")
    assert res.exit_code in (1, 2), res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)


# --- names and malformed inputs -----------------------------------------------------------------

def test_file_names_with_markup_are_printed_as_they_are(tmp_path):
    folder = tmp_path / "r["
    folder.mkdir()
    toml, _ = _vehicle(folder, "a]$\\foo$[bold].toml")
    res = _run("vehicle", "--vehicle", toml)
    assert res.exit_code == 0, res.output
    assert "r[/a]$\\foo$[bold].toml" in "".join(res.output.split())


@pytest.mark.parametrize("content,message", [
    (b"\x00\x01\x02binary", "a NUL byte: a binary file"),
    ("caf\u00e9 = 1\n".encode("latin-1"), "not UTF-8 text"),
    ("x = 1\n".encode("utf-16"), "UTF-16 text"),
    (b"x = " + b"[" * 2000 + b"]" * 2000 + b"\n", "nested too deeply"),
])
def test_undecodable_vehicle_refused_in_one_line(tmp_path, content, message):
    path = tmp_path / "v.toml"
    path.write_bytes(content)
    res = _run("vehicle", "--vehicle", path)
    assert res.exit_code == 1 and message in res.output and len(res.output.strip().splitlines()) == 1


@pytest.mark.parametrize("section,key,value,message", [
    ("airframe", "mass_kg", "1e308", "[airframe] mass_kg: must be in [0.001, 10000]"),
    ("rotor", "diameter_m", "1e200", "[rotor] diameter_m: must be in [0.001, 50]"),
    ("servo", "time_constant_s", "1e-300", "[servo] time_constant_s: must be in [0.0001, 100]"),
    ("imu", "rate_hz", "333", "not a whole number of microseconds"),
])
def test_vehicle_values_that_overflow_refused_with_the_key(tmp_path, section, key, value, message):
    toml, _ = _vehicle(tmp_path)
    text = toml.read_text(encoding="utf-8")
    lines = [f"{key} = {value}" if ln.split("=")[0].strip() == key else ln for ln in text.splitlines()]
    toml.write_text("\n".join(lines) + "\n", encoding="utf-8")
    res = _run("vehicle", "--vehicle", toml)
    assert res.exit_code == 1 and message in res.output


def test_effect_parameter_out_of_range_refused(tmp_path):
    toml, _ = _vehicle(tmp_path)
    with toml.open("a", encoding="utf-8") as fh:
        fh.write("\n[effects.body_drag]\ndrag_coefficient_factor = 1e300\n")
    res = _run("vehicle", "--vehicle", toml)
    assert res.exit_code == 1 and "[effects.body_drag] drag_coefficient_factor: must be in [0, 100]" in res.output


def test_effect_ranges_name_every_effect_parameter():
    from zgtool.dynamics.effects import EFFECT_PARAMETERS
    from zgtool.vehicle.load import EFFECT_RANGES

    assert {k: set(v) for k, v in EFFECT_RANGES.items()} == {k: set(v) for k, v in EFFECT_PARAMETERS.items()}
    for name, params in EFFECT_PARAMETERS.items():
        for key, (default, _, _) in params.items():
            lo, hi = EFFECT_RANGES[name][key]
            assert lo <= default <= hi


@pytest.mark.parametrize("text,message", [
    ("[dispersion]\nmass_rel_sigm = 0.03\n", "mass_rel_sigm: unknown key"),
    ("dispersion = 5\n", "[dispersion]: must be a table"),
    ("[faults]\nkinds = []\n", "non-empty list"),
    ("[faults]\nwindow_s = [\"a\", 2]\n", "window_s: needs [start, end]"),
    ("[extra]\n", "extra: unknown key"),
])
def test_dispersion_file_refused(tmp_path, text, message):
    from zgtool.sim.montecarlo import _DISPERSION_KEYS, load_dispersions

    path = tmp_path / "d.toml"
    full = "[dispersion]\n" + "".join(f"{k} = 0.1\n" for k in _DISPERSION_KEYS)
    path.write_text(text if not text.startswith("[faults]") else full + text, encoding="utf-8")
    with pytest.raises(ZgtoolError, match=None) as err:
        load_dispersions(path)
    assert message in str(err.value)


@pytest.mark.parametrize("edit,message", [
    (lambda d: d["roll"]["rate"].update(kp="3"), "field 'roll.rate': gain kp: must be a number in [0, 1e+06], got a string"),
    (lambda d: d["roll"]["rate"].update(kp=1e308), "got 1e+308"),
    (lambda d: d.update(accel_filter_hz=-5), "field 'accel_filter_hz': must be a number in (0, 10000] Hz"),
    (lambda d: d.update(rol={}), "field 'rol': unknown key"),
    (lambda d: d["pitch"].update(rate=[1, 2]), "field 'pitch.rate': must be an object"),
])
def test_gains_file_refused_with_the_field(tmp_path, edit, message):
    from zgtool.control.gains import load_gains, loop_shaping_gains

    doc = loop_shaping_gains(__import__("zgtool.vehicle", fromlist=["load_vehicle"]).load_vehicle()).to_dict()
    edit(doc)
    path = tmp_path / "g.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ZgtoolError) as err:
        load_gains(path)
    assert message in str(err.value)


_WARN_THEN = '''
import sys, warnings
from zgtool.cli.common import handle_errors
from zgtool.cli.main import app, run
from zgtool.errors import ZgtoolError

@app.command("warn-then")
@handle_errors
def _warn_then(refuse: bool = True):
    warnings.warn("invalid value encountered in divide", RuntimeWarning)
    if refuse:
        raise ZgtoolError("x.csv: field 'a', row 2: refused")

sys.argv = ["zgtool", "warn-then", *sys.argv[1:]]
run()
'''


@pytest.mark.parametrize("flag,code", [("--refuse", 1), ("--no-refuse", 0)])
def test_warnings_never_precede_a_refusal(flag, code):
    res = subprocess.run([sys.executable, "-c", _WARN_THEN, flag], capture_output=True, text=True, cwd=REPO,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == code
    lines = res.stderr.strip().splitlines()
    if code == 1:
        assert lines == ["zgtool: error: x.csv: field 'a', row 2: refused"]
    else:
        assert any("RuntimeWarning: invalid value" in ln for ln in lines)   # shown after a success


_sweep_spec = st.builds(lambda name, lo, hi, n: f"{name}={lo}:{hi}:{n}",
                        st.sampled_from(["mass_kg", "airframe.mass_kg", "diameter_m", "ceiling_m", "x", ""]),
                        _option_value, _option_value, st.one_of(st.integers(-5, 10 ** 12).map(str), _option_value))


@settings(max_examples=40)
@given(spec=_sweep_spec)
def test_size_sweep_parsing_never_tracebacks(tmp_path_factory, spec):
    """A generated NAME=LO:HI:N is refused (exit 1 or 2, one line) or parsed, and then the guard
    stops the run (--json aimed at the vehicle): never a traceback, never a huge allocation."""
    folder = tmp_path_factory.mktemp("z")
    toml, _ = _vehicle(folder)
    res = _run("size", "--vehicle", toml, "--json", toml, "--out", folder / "o", "--sweep", spec)
    assert res.exit_code in (1, 2), res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
