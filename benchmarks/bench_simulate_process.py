"""Benchmark: one `zgtool simulate` process, warm, with and without its figures (issue 13: under
3 s warm), and where the time goes.

1. ``zgtool simulate --out TMP`` and ``zgtool simulate --no-figures --out TMP``, each in its own
   process, alternating, after one warm-up run of each (the on-disk caches - numba kernels, the
   stand fit, the tuned gains - are then warm); the median of ``--runs`` (default 3) each.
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
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ZGTOOL = [sys.executable, "-m", "zgtool"]
CASES = {"simulate": [], "simulate --no-figures": ["--no-figures"]}
#: Frames that wrap the whole run (their cumulative time is the run's).
_WRAPPERS = re.compile(r"runpy|importlib|typer|click|<string>|builtins.exec|zgtool/__main__|cli/main.py|"
                       r"cli/common.py")


def run_once(args: list[str], out: Path, prefix: list[str] | None = None) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run([*(prefix or ZGTOOL), "simulate", *args, "--out", str(out)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"zgtool simulate {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
    return wall, proc.stderr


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
    walls = {k: [] for k in CASES}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, extra in CASES.items():           # warm-up: fills every on-disk cache
            run_once(extra, folder / f"warm-{len(extra)}")
        for r in range(args.runs):
            for name, extra in CASES.items():
                wall, _ = run_once(extra, folder / f"run{r}-{len(extra)}")
                walls[name].append(wall)
                print(f"run {r + 1}: zgtool {name:22s} {wall:6.2f} s", flush=True)
        print(f"\nmedians of {args.runs} warm runs ({os.cpu_count()} cores):")
        for name, w in walls.items():
            print(f"  zgtool {name:22s} {statistics.median(w):6.2f} s (target < 3 s)")
        _, err = run_once(["--no-figures"], folder / "imports", [sys.executable, "-X", "importtime", "-m", "zgtool"])
        import_summary(err)
        prof = folder / "simulate.prof"
        run_once([], folder / "profiled", [sys.executable, "-m", "cProfile", "-o", str(prof), "-m", "zgtool"])
        profile_summary(prof)


if __name__ == "__main__":
    main()
