"""Outputs never land on inputs, nor on each other (SPEC 5: inputs are never modified).

Every command calls :func:`check_outputs` with all the files it reads (the stand or fit file a
vehicle names counts: :func:`vehicle_inputs`) and all the files and folders it will write, before
it computes anything. Two paths are the same file when they resolve to the same path (symbolic
links followed) or, for files that exist, when they share ``(st_dev, st_ino)`` (hard links).
``-`` is standard output; a device or FIFO (``/dev/stdout``, ``/dev/null``) is written through, so
it is never an input's replacement and several outputs may share it.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from zgtool.errors import ZgtoolError
from zgtool.io.atomic import is_stream_target

#: Longest file-name component most file systems take (POSIX NAME_MAX on Linux).
NAME_MAX = 255


@dataclass(frozen=True)
class RunFolder:
    """A folder a command writes: ``names`` are the files it puts there; ``whole`` means the
    folder is replaced as a unit (a run folder), so no input may live inside it."""
    label: str
    path: Path | None
    names: tuple[str, ...] = ()
    whole: bool = True


def vehicle_inputs(vehicle) -> list[Path]:
    """The files a loaded vehicle was read from besides its TOML: the stand CSV or fit JSON."""
    spec = getattr(vehicle, "thrust_curve", None)
    return [p for p in (getattr(spec, "stand_csv", None), getattr(spec, "fit_json", None)) if p is not None]


def _identity(path: Path) -> tuple[Path, tuple[int, int] | None]:
    resolved = path.resolve()
    try:
        st = os.stat(path)
    except OSError:
        return resolved, None
    return resolved, (st.st_dev, st.st_ino)


def check_location(label: str, path: Path, *, folder: bool = False) -> None:
    """Refuse a path that cannot be written: a name too long, a parent that is a file, a folder
    where a file is wanted (and the reverse)."""
    for part in path.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise ZgtoolError(f"{label} {path}: a name in the path is longer than {NAME_MAX} bytes")
    if path.exists():
        if folder and not path.is_dir():
            raise ZgtoolError(f"{label} {path}: exists and is not a folder")
        if not folder and path.is_dir():
            raise ZgtoolError(f"{label} {path}: is a folder, expected a file")
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise ZgtoolError(f"{label} {path}: {parent} is a file, not a folder")
            break


def check_outputs(inputs: Iterable, outputs: Sequence[tuple[str, object]],
                  folders: Sequence[RunFolder] = ()) -> None:
    """Refuse (ZgtoolError) an output that is an input or another output of the same command."""
    ins = [(Path(p), *_identity(Path(p))) for p in inputs if p is not None and str(p) != "-"]
    outs = list(outputs)
    for folder in folders:
        if folder.path is None:
            continue
        check_location(folder.label, folder.path, folder=True)
        if folder.whole:
            _refuse_inputs_inside(folder, ins)
        outs += [(folder.label, folder.path / name) for name in folder.names]
    seen: list[tuple[str, Path, Path, tuple[int, int] | None]] = []
    stdout_user = _stdout_output(outs)
    for label, raw in outs:
        if raw is None:
            continue
        if str(raw) == "-":
            if label != stdout_user:
                raise ZgtoolError(f"{label} -: standard output is already taken by {stdout_user}")
            continue
        path = Path(raw)
        check_location(label, path)
        resolved, ident = _identity(path)
        for in_path, in_resolved, in_ident in ins:
            if resolved == in_resolved or (ident is not None and ident == in_ident):
                raise ZgtoolError(f"{label} {path}: would overwrite the input {in_path}")
        if is_stream_target(path):
            continue
        for other_label, other, o_resolved, o_ident in seen:
            if resolved == o_resolved or (ident is not None and ident == o_ident):
                raise ZgtoolError(f"{label} {path}: the same file as {other_label} {other}")
        seen.append((label, path, resolved, ident))


def _stdout_output(outs) -> str | None:
    """The label of the one output written to ``-``; the tables then go to stderr, so stdout
    carries the JSON alone (``zgtool vehicle --json - | jq``)."""
    from zgtool.cli.common import console

    users = [label for label, raw in outs if raw is not None and str(raw) == "-"]
    console.file = sys.stderr if users else None   # None: rich's own, dynamic sys.stdout
    return users[0] if users else None


def _refuse_inputs_inside(folder: RunFolder, ins) -> None:
    root = folder.path.resolve()
    for in_path, in_resolved, _ in ins:
        if in_resolved == root or in_resolved.is_relative_to(root):
            raise ZgtoolError(f"{folder.label} {folder.path}: holds the input {in_path} "
                              "(the folder is written as a whole)")
