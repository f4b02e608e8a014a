"""The layout: imports point down the floors, no cycles (counting imports inside functions), one
face (`import zgtool`), and the reference mission's summary unchanged by re-layering."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "zgtool"
GOLDEN = Path(__file__).parent / "data" / "golden" / "reference_summary.json"

#: The floors, bottom first (ARCHITECTURE.md). A module may import its own floor or below.
FLOORS = [
    {"constants", "errors", "version", "atmosphere", "modes", "jit"},
    {"io", "models", "figures"},
    {"sysid", "sizing"},
    {"vehicle"},
    {"dynamics", "report"},
    {"control", "safety"},
    {"flight"},
    {"sim"},
    {"tuning", "diagnosis"},
    {"api"},
    {"cli", "__main__"},
]
FLOOR_OF = {name: i for i, floor in enumerate(FLOORS) for name in floor}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every zgtool module a file imports, at any depth of the AST (functions included)."""
    mod = _module_name(path)
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("zgtool")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".")[: len(mod.split(".")) - node.level + (path.name == "__init__.py")]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("zgtool"):
                out.add(target)
                out |= {f"{target}.{a.name}" for a in node.names}
    return out


def _package_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _package_graph() -> dict[str, set[str]]:
    modules = {_module_name(p) for p in PKG.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for path in PKG.rglob("*.py"):
        src = _package_of(_module_name(path))
        for target in _imports(path):
            if target not in modules:       # "pkg.module.name" forms: keep the module part
                continue
            dst = _package_of(target)
            if src and dst and dst != src:
                graph.setdefault(src, set()).add(dst)
    return graph


def test_every_package_has_a_floor():
    packages = {p.stem if p.is_file() else p.name for p in PKG.iterdir()
                if (p.suffix == ".py" and p.stem != "__init__") or (p.is_dir() and (p / "__init__.py").exists())}
    assert packages <= set(FLOOR_OF), f"packages with no floor in FLOORS: {sorted(packages - set(FLOOR_OF))}"


def test_imports_point_down_only():
    upward = [(a, b) for a, targets in _package_graph().items() for b in targets if FLOOR_OF[b] > FLOOR_OF[a]]
    assert not upward, f"imports that run up a floor: {sorted(upward)}"


def test_no_import_cycle_between_packages():
    graph = _package_graph()

    def reaches(start: str) -> set[str]:
        seen, stack = set(), [start]
        while stack:
            for nxt in graph.get(stack.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append(nxt)
        return seen

    cycles = sorted(p for p in graph if p in reaches(p))
    assert not cycles, f"packages on an import cycle: {cycles}"


def test_the_face_resolves_every_public_name():
    import zgtool

    missing = [n for n in zgtool.__all__ if getattr(zgtool, n, None) is None]
    assert not missing
    assert callable(zgtool.simulate) and callable(zgtool.diagnose) and callable(zgtool.tune)


def test_importing_zgtool_loads_nothing_heavy():
    code = ("import sys, zgtool; zgtool.load_vehicle; "
            "print(','.join(m for m in ('control', 'matplotlib', 'scipy.signal') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""


def _readme_python_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python use", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "README's Python use section has no ```python block"
    return blocks[0]


@pytest.mark.slow
def test_readme_python_example_runs(tmp_path):
    # The README's example, as a user pastes it: flies, scores, diagnoses and tunes from `zgtool` alone.
    out = subprocess.run([sys.executable, "-c", _readme_python_example()], capture_output=True, text=True,
                         cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "completed" in out.stdout and "effect: none" in out.stdout


def test_reference_mission_summary_is_unchanged(reference_vehicle):
    # Re-layering moves code, not physics: the reference mission (seed 0) gives the same
    # summary as before, to the last digit (the golden file was written by the code before).
    from zgtool import simulate

    result = simulate(reference_vehicle, seed=0)
    summary = json.loads(json.dumps(result.to_dict(reference_vehicle)))
    golden = json.loads(GOLDEN.read_text())
    assert _subset_differences(golden, summary) == []


def _subset_differences(golden, got, where="summary") -> list[str]:
    """Where ``got`` differs from ``golden`` on golden's keys (keys added since are allowed)."""
    if isinstance(golden, dict) and isinstance(got, dict):
        return [d for k, v in golden.items()
                for d in (_subset_differences(v, got[k], f"{where}.{k}") if k in got else [f"{where}.{k}: missing"])]
    return [] if golden == got else [f"{where}: {got!r} != golden {golden!r}"]
