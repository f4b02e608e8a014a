"""Benchmark: one `zgtool simulate` process, warm, with and without its figures (issue 13: under
3 s warm), one `zgtool vehicle` process (under 0.5 s warm), and where the time goes.

1. ``zgtool simulate --out TMP``, ``zgtool simulate --no-figures --out TMP`` and ``zgtool
   vehicle``, each in its own process, in turn, after one warm-up run of each (the on-disk caches
   - numba kernels, the stand fit, the tuned gains, Python's bytecode - are then warm); the
   median of ``--runs`` (default 3) each, wall time and the process's CPU time (user + system:
   on a machine shared with other work, the wall time also holds the waits for a core). The
   warm-up runs with Python's bytecode cache written (``PYTHONDONTWRITEBYTECODE`` unset), as an
   installed zgtool has it (pip compiles the modules at install); without it every run compiles
   zgtool's ~90 modules again (about 0.13 s).
2. ``python -X importtime`` of one run: the imports that take longest (cumulative, packages
   imported directly by zgtool's modules or at the top), and their total.
3. A cProfile of one run (with figures), by cumulative time, top 15 of zgtool's own functions
   and the imports (the frames that wrap the whole run left out).

Run: ``python benchmarks/bench_simulate_process.py [--runs 3]``
"""

from __future__ import annotations

import argparse
import io
import os
import pstats
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ZGTOOL = [sys.executable, "-m", "zgtool"]
#: name -> (arguments, target s)
CASES = {"simulate": (["simulate"], 3.0), "simulate --no-figures": (["simulate", "--no-figures"], 3.0),
         "vehicle": (["vehicle"], 0.5)}
#: Frames that wrap the whole run (their cumulative time is the run's).
_WRAPPERS = re.compile(r"runpy|importlib|typer|click|<string>|builtins.exec|zgtool/__main__|cli/main.py|"
                       r"cli/common.py")


def run_once(args: list[str], out: Path, prefix: list[str] | None = None,
             env: dict | None = None) -> tuple[float, float, str]:
    """(wall s, CPU s of the child, its stderr) of one ``zgtool ARGS`` (``--out OUT`` for simulate)."""
    argv = [*(prefix or ZGTOOL), *args, *(["--out", str(out)] if args[0] == "simulate" else [])]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"zgtool {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.stderr


def import_summary(stderr: str, top: int = 15) -> None:
    rows = []
    for line in stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if m:
            rows.append((int(m.group(2)) / 1e6, len(m.group(3)) // 2, m.group(4)))
    total = sum(c for c, depth, _ in rows if depth == 0)
    print(f"\nimports (python -X importtime, one run with --no-figures): {total:.2f} s in all; "
          f"slowest at the top two levels (cumulative s):")
    for cum, depth, name in sorted((r for r in rows if r[1] <= 1), reverse=True)[:top]:
        print(f"  {cum:6.3f}  {'  ' * depth}{name}")


def profile_summary(prof: Path, top: int = 15) -> None:
    out = io.StringIO()
    stats = pstats.Stats(str(prof), stream=out)
    stats.sort_stats("cumulative")
    rows = []
    for func, (_, _, _, cum, _) in stats.stats.items():
        where = f"{func[0]}:{func[1]}({func[2]})"
        if not _WRAPPERS.search(where) and ("zgtool/" in where or "__import__" in where):
            rows.append((cum, where))
    rows.sort(reverse=True)
    total = max(cum for (_, _, _, cum, _) in stats.stats.values())
    print(f"\ncProfile of one run with figures ({total:.2f} s under the profiler), cumulative, top {top}:")
    for cum, where in rows[:top]:
        short = re.sub(r".*/site-packages/", "", where)
        short = re.sub(r".*/(zgtool/)", r"\1", short)
        print(f"  {cum:6.2f} s  {100 * cum / total:4.0f} %  {short}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    walls, cpus = {k: [] for k in CASES}, {k: [] for k in CASES}
    writing = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for k, (argv, _) in enumerate(CASES.values()):  # warm-up: fills every on-disk cache
            run_once(argv, folder / f"warm-{k}", env=writing)
        for r in range(args.runs):
            for k, (name, (argv, _)) in enumerate(CASES.items()):
                wall, cpu, _ = run_once(argv, folder / f"run{r}-{k}")
                walls[name].append(wall)
                cpus[name].append(cpu)
                print(f"run {r + 1}: zgtool {name:22s} {wall:6.2f} s wall, {cpu:5.2f} s CPU", flush=True)
        print(f"\nmedians of {args.runs} warm runs ({os.cpu_count()} cores):")
        for name, (_, target) in CASES.items():
            print(f"  zgtool {name:22s} {statistics.median(walls[name]):6.2f} s wall, "
                  f"{statistics.median(cpus[name]):5.2f} s CPU (target < {target:g} s)")
        _, _, err = run_once(["simulate", "--no-figures"], folder / "imports",
                             [sys.executable, "-X", "importtime", "-m", "zgtool"])
        import_summary(err)
        prof = folder / "simulate.prof"
        run_once(["simulate"], folder / "profiled", [sys.executable, "-m", "cProfile", "-o", str(prof), "-m", "zgtool"])
        profile_summary(prof)


if __name__ == "__main__":
    main()
