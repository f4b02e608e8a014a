"""Replay the fuzz reproducers of ../shared/fuzz_cases/cases.tsv against this checkout's zgtool.

Usage: python benchmarks/fuzz_cases.py [--cases TSV] [--timeout-s 60] [--only PREFIX] [--jobs N]

Each case runs in a scratch tree laid out as the project expects (``root/`` as the working
folder beside ``shared/``), with a per-case timeout and a 4 GB address-space limit, and is
classified by what it did: ``ok`` (exit 0), ``refuse`` (exit 1, exactly one line
``zgtool: error: ...`` on stderr), ``messy`` (exit 1 with other lines before it, e.g. a
RuntimeWarning), ``usage`` (exit 2), ``traceback``, ``hang`` (timeout), ``memory``. Every file the
command names, and every file of the generated ``overwrite/`` inputs, is hashed before and after:
``modified`` says an input changed. The ``overwrite/...`` rows get a fresh copy of their inputs
each, built here (the shared folder does not ship them). A failing case whose fault lies in a
reader another branch owns (CSV/table readers, ULog reader, report, diagnosis) is marked by that
owner.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import hashlib
import os
import re
import resource
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(os.environ.get("ZGTOOL_ROOT", Path(__file__).resolve().parents[1]))
#: The shared folder beside the checkout (SPEC: ../shared), or $ZGTOOL_SHARED.
SHARED = Path(os.environ.get("ZGTOOL_SHARED", ROOT.parent / "shared"))
MEMORY_LIMIT_BYTES = 4 * 1024 ** 3

#: Which expected outcome accepts which observed class.
ACCEPTS = {
    "refuse": {"refuse"},
    "refuse_or_usage": {"refuse", "usage"},
    "any": {"ok", "refuse", "usage"},
    "ok": {"ok"},
}

#: Files of other branches: a failure whose traceback ends there is theirs.
OWNERS = (("zgtool/io/csvlog.py", "theirs:tables"), ("zgtool/io/foreign_accel.py", "theirs:tables"),
          ("zgtool/sysid/stand_io.py", "theirs:tables"), ("zgtool/io/ulog", "theirs:ulog"),
          ("zgtool/report/", "theirs:report"), ("zgtool/diagnosis/", "theirs:diagnose"))
#: Rows whose expectation cannot hold as written: the vehicle in names/r[/ names its stand as
#: ../../base/thrust_stand.csv, which from that folder does not exist (the '/' in 'r[/a].toml'
#: made a sub-folder), so a clean refusal naming the missing file is the right answer.
CASE_DEFECTS = {"names/vehicle/1": "case: stand path", "names/sim/1": "case: stand path"}
#: Case-id prefixes whose wrong exit 0 is a reader's (no traceback to point at the file).
ID_OWNERS = (("csv/info/", "theirs:tables"), ("csv/report/", "theirs:report"), ("ulog/", "theirs:ulog"),
             ("mut/ulog/", "theirs:ulog"), ("cli/diagopt/nan_gyro", "theirs:diagnose"))


@dataclass
class Outcome:
    case_id: str
    expected: str
    observed: str
    exit_code: int | None
    one_line: bool
    traceback: bool
    modified: bool
    timed_out: bool
    seconds: float
    first_line: str
    owner: str = ""

    @property
    def passed(self) -> bool:
        return self.observed in ACCEPTS[self.expected] and not self.modified


def read_cases(tsv: Path) -> list[tuple[str, str, str, str]]:
    rows = []
    for line in tsv.read_text(encoding="utf-8").splitlines()[1:]:
        if line.strip():
            case_id, observed, expected, command = line.split("\t", 3)
            rows.append((case_id, observed, expected, command))
    return rows


def build_tree(scratch: Path) -> Path:
    """scratch/shared/fuzz_cases with links to the real cases, a base/ holding a vehicle.toml *file*
    (paths/..._parent_is_file use it as a parent folder); returns scratch/root (the cwd)."""
    real = SHARED / "fuzz_cases"
    fuzz = scratch / "shared" / "fuzz_cases"
    (fuzz / "cases").mkdir(parents=True)
    for sub in (real / "cases").iterdir():
        (fuzz / "cases" / sub.name).symlink_to(sub)
    base = fuzz / "base"
    base.mkdir()
    for item in (real / "base").iterdir():
        (base / item.name).symlink_to(item)
    vehicle_text = _vehicle_text(stand="thrust_stand.csv")
    (base / "vehicle.toml").write_text(vehicle_text, encoding="utf-8")
    (scratch / "root").mkdir()
    (scratch / "out").mkdir()
    return scratch / "root"


def _vehicle_text(stand: str) -> str:
    ref = (ROOT / "zgtool" / "vehicle" / "reference" / "vehicle.toml").read_text(encoding="utf-8")
    return re.sub(r'^stand_csv\s*=.*$', f'stand_csv = "{stand}"', ref, flags=re.M)


def build_overwrite(fuzz: Path, gains_json: Path) -> None:
    """The inputs of the overwrite/... rows (fresh per case: those rows destroy them today)."""
    real_base = SHARED / "fuzz_cases" / "base"
    ow = fuzz / "cases" / "overwrite"
    if ow.is_symlink() or ow.exists():
        shutil.rmtree(ow) if not ow.is_symlink() else ow.unlink()
    (ow / "sd17").mkdir(parents=True)
    shutil.copy(real_base / "thrust_stand.csv", ow / "thrust_stand.csv")
    shutil.copy(real_base / "thrust_stand.csv", ow / "sd17" / "thrust_stand.csv")
    for name in ("v1", "v2", "v2b", "v5", "v5b", "v7", "v16"):
        (ow / f"{name}.toml").write_text(_vehicle_text("thrust_stand.csv"), encoding="utf-8")
    (ow / "sd17" / "v17.toml").write_text(_vehicle_text("thrust_stand.csv"), encoding="utf-8")
    for name in ("l2", "l2b", "l3", "l4", "l4b", "l16", "l18", "l19"):
        shutil.copy(real_base / "mission" / "flight.csv", ow / f"{name}.csv")
    (ow / "l18_link.json").symlink_to("l18.csv")
    os.link(ow / "l19.csv", ow / "l19_hard.json")
    # the row names no input at v5b.png: made a hard link of the vehicle, it tests the inode check
    os.link(ow / "v5b.toml", ow / "v5b.png")
    for name in ("s5", "s5b"):
        shutil.copy(real_base / "servo_sweep_small.csv", ow / f"{name}.csv")
    shutil.copy(gains_json, ow / "g8.json")
    shutil.copy(ROOT / "zgtool" / "sim" / "dispersions.toml", ow / "d9.toml")


def _hash_inputs(cwd: Path, argv: list[str], extra_dir: Path | None) -> dict[str, str]:
    files = set()
    for arg in argv:
        p = (cwd / arg) if not os.path.isabs(arg) else Path(arg)
        try:
            if p.is_file():
                files.add(p.resolve())
        except (OSError, ValueError):
            pass
    if extra_dir is not None and extra_dir.exists():
        files.update(p.resolve() for p in extra_dir.rglob("*") if p.is_file())
    out = {}
    for f in files:
        if str(f).startswith("/dev/") or str(f).startswith("/proc/"):
            continue
        try:
            out[str(f)] = hashlib.sha256(f.read_bytes()).hexdigest()
        except OSError:
            pass
    return out


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))
    os.setsid()


def classify(code: int | None, stderr: str, timed_out: bool) -> str:
    if timed_out:
        return "hang"
    if "MemoryError" in stderr or (code is not None and code < 0):
        return "memory" if "MemoryError" in stderr or code == -9 else f"signal{-code}"
    if "Traceback (most recent call last)" in stderr:
        return "traceback"
    if code == 0:
        return "ok"
    if code == 2:
        return "usage"
    if code == 1:
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        return "refuse" if len(lines) == 1 and lines[0].startswith("zgtool: error:") else "messy"
    return f"exit{code}"


def owner_of(case_id: str, stderr: str) -> str:
    frames = re.findall(r'File "([^"]+)", line \d+', stderr)
    zg = [f for f in frames if "/zgtool/" in f]
    for frame in reversed(zg):   # the deepest frame in a file another branch owns
        for needle, owner in OWNERS:
            if needle in frame:
                return owner
    if zg:
        return ""
    for prefix, owner in ID_OWNERS:
        if case_id.startswith(prefix):
            return owner
    return ""


def run_case(row, scratch_parent: Path, gains_json: Path, timeout_s: float) -> Outcome:
    case_id, _, expected, command = row
    scratch = Path(tempfile.mkdtemp(prefix="case.", dir=scratch_parent))
    cwd = build_tree(scratch)
    fuzz = scratch / "shared" / "fuzz_cases"
    ow = None
    if "overwrite/" in command:
        (fuzz / "cases" / "overwrite").unlink(missing_ok=True)
        build_overwrite(fuzz, gains_json)
        ow = fuzz / "cases" / "overwrite"
    argv = shlex.split(command.replace("$OUT", str(scratch / "out")))
    assert argv[0] == "zgtool"
    for arg in argv:   # output folders the command names under $OUT
        if arg.startswith(str(scratch / "out")):
            with contextlib.suppress(OSError):
                Path(arg).parent.mkdir(parents=True, exist_ok=True)
    before = _hash_inputs(cwd, argv[1:], ow)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "120", "PYTHONWARNINGS": ""}
    t0 = time.monotonic()
    timed_out = False
    proc = subprocess.Popen([sys.executable, "-m", "zgtool", *argv[1:]], cwd=cwd, env=env,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=_limit_memory)
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        timed_out = True
        os.killpg(proc.pid, 9)
        _, err = proc.communicate()
    seconds = time.monotonic() - t0
    stderr = err.decode("utf-8", "replace")
    after = _hash_inputs(cwd, argv[1:], ow)
    modified = any(after.get(k) != v for k, v in before.items())
    observed = classify(proc.returncode, stderr, timed_out)
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    outcome = Outcome(case_id, expected, observed, None if timed_out else proc.returncode,
                      len(lines) == 1, "Traceback (most recent" in stderr, modified, timed_out, seconds,
                      (lines[-1] if lines else "")[:110])
    if not outcome.passed:
        outcome.owner = CASE_DEFECTS.get(case_id) if outcome.observed == "refuse" else None
        outcome.owner = outcome.owner or owner_of(case_id, stderr)
    shutil.rmtree(scratch, ignore_errors=True)
    return outcome


def make_gains(scratch_parent: Path) -> Path:
    target = scratch_parent / "gains.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-m", "zgtool", "tune", "--json", str(target), "--no-plots"],
                   cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL)
    return target


def print_table(outcomes: list[Outcome]) -> None:
    head = f"{'id':44} {'expected':15} {'observed':9} {'exit':>4} 1ln tb  mod hang {'s':>5}  verdict"
    print(head)
    print("-" * len(head))
    for o in outcomes:
        verdict = "PASS" if o.passed else ("FAIL " + o.owner).strip()
        print(f"{o.case_id:44} {o.expected:15} {o.observed:9} {'' if o.exit_code is None else o.exit_code:>4} "
              f"{'y' if o.one_line else 'n':>3} {'y' if o.traceback else 'n':>2} {'y' if o.modified else 'n':>4} "
              f"{'y' if o.timed_out else 'n':>4} {o.seconds:5.1f}  {verdict}")
        if not o.passed:
            print(f"{'':46}{o.first_line}")


def summarize(outcomes: list[Outcome]) -> None:
    from collections import Counter

    kinds = Counter(o.observed for o in outcomes)
    wrong_ok = sum(1 for o in outcomes if o.observed == "ok" and o.expected in ("refuse", "refuse_or_usage"))
    fails = [o for o in outcomes if not o.passed]
    mine = [o for o in fails if not o.owner]
    defects = [o for o in fails if o.owner.startswith("case:")]
    print()
    print(f"cases {len(outcomes)}: pass {len(outcomes) - len(fails)}, fail {len(fails)} "
          f"({len(mine)} not owned by another branch, {len(defects)} case defects)")
    print("observed: " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())))
    print(f"wrong exit 0: {wrong_ok}; inputs modified: {sum(o.modified for o in outcomes)}")
    owners = Counter(o.owner or "fuzz" for o in fails)
    print("failures by owner: " + ", ".join(f"{k} {v}" for k, v in sorted(owners.items())))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=Path, default=SHARED / "fuzz_cases" / "cases.tsv")
    parser.add_argument("--timeout-s", type=float, default=60.0)
    parser.add_argument("--only", default="", help="run the cases whose id starts with this")
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args()
    rows = [r for r in read_cases(args.cases) if r[0].startswith(args.only)]
    with tempfile.TemporaryDirectory(prefix="zgfuzz.") as tmp:
        scratch_parent = Path(tmp)
        gains = make_gains(scratch_parent)
        with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
            outcomes = []
            for o in pool.map(lambda r: run_case(r, scratch_parent, gains, args.timeout_s), rows):
                outcomes.append(o)
                print(f"  {len(outcomes)}/{len(rows)} {o.case_id}: {o.observed}", file=sys.stderr, flush=True)
    print_table(outcomes)
    summarize(outcomes)


if __name__ == "__main__":
    main()
