"""Start-up: a command imports what it uses. `zgtool vehicle` loads neither pandas, scipy's
signal package nor matplotlib nor the other commands' modules; `zgtool simulate --no-figures`
flies, scores and writes its log without pandas or matplotlib; the lazily built command table
still lists, orders and suggests every command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from zgtool.cli.main import COMMANDS, app

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("pandas", "scipy.signal", "matplotlib")


def _modules_after(args: list[str], cwd: Path) -> list[str]:
    """The modules a fresh interpreter holds after ``zgtool ARGS`` (run through the same entry
    point as the console script), the command's own output discarded."""
    code = ("import contextlib, io, json, sys\n"
            "from zgtool.cli.main import run\n"
            f"sys.argv = ['zgtool', *{args!r}]\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n        run()\n    except SystemExit as exc:\n        code = exc.code\n"
            "print(json.dumps([code, sorted(sys.modules)]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=cwd)
    assert out.returncode == 0, out.stderr
    code, modules = json.loads(out.stdout.strip().splitlines()[-1])
    assert code == 0, out.stderr
    return modules


def test_vehicle_imports_no_table_reader_filter_plotting_or_other_command(tmp_path):
    modules = _modules_after(["vehicle"], tmp_path)
    assert "zgtool.vehicle" in modules and "zgtool.cli.vehicle" in modules      # it did run
    assert [m for m in modules if m in HEAVY] == []
    others = {f"zgtool.cli.{m}" for m in COMMANDS.values()} - {"zgtool.cli.vehicle"}
    assert others.isdisjoint(modules)


def test_simulate_without_figures_needs_neither_pandas_nor_matplotlib(tmp_path):
    modules = _modules_after(["simulate", "--no-figures", "--max-time-s", "2", "--out", str(tmp_path / "run")],
                             tmp_path)
    assert (tmp_path / "run" / "flight.csv").is_file()
    assert "scipy.signal" in modules                  # the score's low-pass
    assert "pandas" not in modules and "matplotlib" not in modules


def test_help_lists_every_command_in_the_workflow_order():
    res = CliRunner().invoke(app, ["--help"])
    assert res.exit_code == 0
    listed = [line.split()[0] for line in res.output.split("Commands:")[1].splitlines()
              if line.startswith("  ") and not line.startswith("   ")]
    assert listed == list(COMMANDS) == ["vehicle", "size", "tune", "simulate", "report", "diagnose", "sysid", "log"]
    assert "Fly the microgravity mission" in res.output          # each command's own help line


def test_a_mistyped_command_is_refused_with_a_suggestion():
    res = CliRunner().invoke(app, ["simulat"])
    assert res.exit_code == 2
    assert "No such command 'simulat'" in res.output and "Did you mean 'simulate'?" in res.output
    res = CliRunner().invoke(app, ["sysid", "--help"])         # a group of commands, built on demand
    assert res.exit_code == 0 and "servo" in res.output and "thrust" in res.output


def test_commands_are_registered_by_their_modules():
    # every entry of the table is a module whose register(app) adds that very command
    for name, module in COMMANDS.items():
        assert (ROOT / "zgtool" / "cli" / f"{module}.py").is_file()
        res = CliRunner().invoke(app, [name, "--help"])
        assert res.exit_code == 0 and f"zgtool {name}" in res.output, name
