"""Is the accelerometer believable, and are its units what they are said to be? (issue 12)

Two checks a report makes after reading and before scoring:

* units: the specific force at rest (or, without a rest, the log's median) must read about
  1 g in the unit the data are said to be in (``--acc-unit``, or a column name's suffix), and the
  median sample interval must be an accelerometer's in the time unit said (``--time-unit``).
  The candidate units are factors of 9.8 (g to m/s^2) and 1000 (mg to g; s to ms to us) apart,
  so at most one of them puts the data in the plausible band: that one is the unit the data
  "look like", named in the refusal.
* the sensor: a channel that is all zero, constant, clipped (held at its extreme), or a log
  that sits still at a level far from 1 g, cannot verify a level: NOT VERIFIABLE, never PASS.
"""

from __future__ import annotations

import re

import numpy as np

from zgtool.constants import G0
from zgtool.errors import ZgtoolError

ACC_UNIT_TO_MPS2 = {"mps2": 1.0, "g": G0, "mg": G0 / 1000.0}
TIME_UNIT_TO_S = {"s": 1.0, "ms": 1.0e-3, "us": 1.0e-6}
ACC_UNIT_WORDS = {"mps2": "m/s^2", "g": "g", "mg": "mg"}
#: At rest an accelerometer reads 1 g; this band allows a tilted or biased phone (0.1 g offsets).
REST_BAND_G = (0.8, 1.25)
#: Without a rest, the median of a flight (mostly 1 g, with hypergravity and reduced gravity).
MEDIAN_BAND_G = (0.5, 2.0)
#: Median sample intervals of accelerometer logs: 1 Hz (a slow logger) to 100 kHz.
INTERVAL_BAND_S = (1.0e-5, 1.0)
#: A stretch at the start or end of a log is "at rest" when |a| varies by less than this share:
#: the project's six real PX4 ULogs sit at 0.15-0.75 %, hand-held phones before a drop at 2-13 % (those
#: are judged on their median instead), a free fall with a 0.1-g offset and 2 mg of noise at 2 %.
REST_STRETCH_S = 1.0
REST_SPREAD = 0.02
#: Clipping: this many consecutive samples held exactly at a channel's extreme, at least
#: CLIP_MIN_G away from the channel's median (far from rest: a saturated range, not quantisation).
CLIP_RUN = 3
CLIP_MIN_G = 0.5

ACC_NAME_UNITS = [(re.compile(r"(_mps2|\(m/s\^?2\)|\(m/s²\)|\(m s\^-2\))\s*$", re.I), "mps2"),
             (re.compile(r"(_mg|\(mg\))\s*$", re.I), "mg"), (re.compile(r"(_g|\(g\))\s*$", re.I), "g")]
TIME_NAME_UNITS = [(re.compile(r"(_ms|\(ms\))\s*$", re.I), "ms"), (re.compile(r"(_us|\((us|µs|μs)\))\s*$", re.I), "us"),
              (re.compile(r"(_s|\(s\))\s*$", re.I), "s")]


def magnitude(acc: np.ndarray) -> np.ndarray:
    """|a| per sample; absurd values overflow to inf quietly (the scorer refuses them in one line)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return np.linalg.norm(acc, axis=1)


def unit_from_names(columns, patterns) -> tuple[str | None, str | None]:
    """(unit, column) that the column names state; refused when they disagree among themselves."""
    found = {}
    for col in columns:
        unit = next((u for rx, u in patterns if rx.search(str(col))), None)
        if unit is not None:
            found.setdefault(unit, col)
    if len(found) > 1:
        shown = ", ".join(f"'{c}' says {u}" for u, c in found.items())
        raise ZgtoolError(f"field '{next(iter(found.values()))}': the column names disagree on the unit ({shown})")
    return next(iter(found.items()), (None, None))


def stated_unit(flag: str | None, option: str, columns, patterns) -> tuple[str | None, str]:
    """(unit, who says so): the option's, else the column names'; a contradiction is refused."""
    named, col = unit_from_names(columns, patterns)
    if flag is not None and named is not None and flag != named:
        raise ZgtoolError(f"field '{col}': the column name says {named} but {option} is {flag}")
    if flag is not None:
        return flag, f"as {option} says"
    return named, f"as the column name '{col}' says"


def rest_level(t_s: np.ndarray, magnitude: np.ndarray) -> tuple[float, float] | None:
    """(median |a|, t) of the steadiest of the first and last REST_STRETCH_S of the log when it
    is steady (relative spread under REST_SPREAD): the vehicle sitting still; else None."""
    best = None
    for sel in (t_s <= t_s[0] + REST_STRETCH_S, t_s >= t_s[-1] - REST_STRETCH_S):
        m = magnitude[sel]
        if m.size < 8 or t_s[-1] - t_s[0] < 3 * REST_STRETCH_S:
            continue
        with np.errstate(all="ignore"):     # inf from absurd values: not steady, refused later
            med = float(np.median(m))
            spread = float(np.std(m)) / med if 0 < med < np.inf else np.inf
        if spread < REST_SPREAD and (best is None or spread < best[2]):
            best = (med, float(t_s[sel][0]), spread)
    return None if best is None else best[:2]


def _reference_level(t_s, magnitude) -> tuple[float, str, tuple[float, float]]:
    """The level units are judged on: at rest when the log shows rest, else the median."""
    rest = rest_level(t_s, magnitude)
    if rest is not None:
        return rest[0], f"at rest (t={rest[1]:.3g} s)", REST_BAND_G
    return float(np.median(magnitude)), "median", MEDIAN_BAND_G


def resolve_acc_unit(t_s, acc_raw: np.ndarray, stated: str | None, stated_by: str, field: str):
    """The acceleration unit to read ``acc_raw`` (file units) in, and a note (or None).

    A stated unit the data contradict (another unit puts them at 1 g, and they sit at rest or
    read over 2 g) is refused; where only the median disagrees (a log mostly in free fall?) it is
    warned. Unstated, the unit the data look like is used and said; m/s^2 when they cannot tell.
    """
    ref, where, band = _reference_level(np.asarray(t_s), magnitude(acc_raw))
    level = {u: ref * f / G0 for u, f in ACC_UNIT_TO_MPS2.items()}
    fits = [u for u in ACC_UNIT_TO_MPS2 if band[0] <= level[u] <= band[1]]
    strong = where != "median" or (stated is not None and level[stated] > band[1])
    if stated is not None and stated in fits:
        return stated, None
    if stated is not None:
        said = (f"field '{field}': the data read {level[stated]:.3g} g {where} in {ACC_UNIT_WORDS[stated]} "
                f"({stated_by})")
        if fits and strong:
            raise ZgtoolError(f"{said}; they look like {ACC_UNIT_WORDS[fits[0]]} ({level[fits[0]]:.3g} g): "
                              f"give --acc-unit {fits[0]} if that is what the log holds")
        alt = f"; as {ACC_UNIT_WORDS[fits[0]]} they would read {level[fits[0]]:.3g} g" if fits else ""
        return stated, f"{said}, far from 1 g{alt}: check the unit"
    if fits and (strong or fits[0] == "mps2"):
        return fits[0], (None if fits[0] == "mps2" else f"field '{field}': no unit given; the data read "
                         f"{level[fits[0]]:.3g} g {where} as {ACC_UNIT_WORDS[fits[0]]}: read as {fits[0]}")
    return "mps2", (f"field '{field}': no unit given and the data do not tell it ({level['mps2']:.3g} g {where} "
                    "as m/s^2): read as m/s^2; give --acc-unit")


def resolve_time_unit(t_raw: np.ndarray, stated: str | None, stated_by: str, field: str):
    """The time unit of ``t_raw``, judged on its median interval like :func:`resolve_acc_unit`."""
    step = float(np.median(np.diff(t_raw)))
    lo, hi = INTERVAL_BAND_S
    fits = [u for u, f in TIME_UNIT_TO_S.items() if lo <= step * f <= hi]
    interval = lambda u: f"{step * TIME_UNIT_TO_S[u]:.3g} s ({1 / (step * TIME_UNIT_TO_S[u]):.4g} Hz)"  # noqa: E731
    if stated is not None and stated in fits:
        return stated, None
    if stated is not None:
        said = f"field '{field}': median sample interval {interval(stated)} in {stated} ({stated_by})"
        if fits:
            raise ZgtoolError(f"{said}; the times look like {fits[0]} ({interval(fits[0])}): "
                              f"give --time-unit {fits[0]} if that is what the log holds")
        return stated, f"{said}: not an accelerometer's sampling, check the unit"
    if "s" in fits or not fits:
        return "s", None if fits else f"field '{field}': median sample interval {interval('s')} in s is unusual"
    return fits[0], f"field '{field}': no time unit given; the sample interval reads {interval(fits[0])} in {fits[0]}"


def accelerometer_problem(t_s: np.ndarray, acc_mps2: np.ndarray, names=("x", "y", "z")) -> str | None:
    """Why this accelerometer cannot verify a level (dead, stuck, clipped, not 1 g at rest), or None."""
    for i, name in enumerate(names):
        ch = acc_mps2[:, i]
        if not np.any(ch):
            return f"field '{name}': reads exactly 0 throughout (a dead sensor)"
        if np.ptp(ch) == 0:
            return f"field '{name}': constant at {ch[0]:.6g} m/s^2 throughout (a stuck sensor)"
        clip = _clipped_at(ch)
        if clip is not None:
            return f"field '{name}': clipped at {clip[0]:.6g} m/s^2 ({clip[1]} samples held there)"
    rest = rest_level(t_s, magnitude(acc_mps2))
    if rest is not None and not REST_BAND_G[0] <= rest[0] / G0 <= REST_BAND_G[1]:
        return (f"the log sits still at t={rest[1]:.3g} s reading {rest[0] / G0:.3g} g; an accelerometer "
                f"at rest reads 1 g ({REST_BAND_G[0]:g}..{REST_BAND_G[1]:g} g accepted)")
    return None


def _clipped_at(ch: np.ndarray) -> tuple[float, int] | None:
    med = None
    for extreme in (float(np.max(ch)), float(np.min(ch))):
        held = ch == extreme
        if np.count_nonzero(held) < CLIP_RUN:     # no run of CLIP_RUN samples: not clipped there
            continue
        med = float(np.median(ch)) if med is None else med      # a full pass: only when needed
        if abs(extreme - med) < CLIP_MIN_G * G0:
            continue
        at = np.concatenate([[False], held, [False]]).astype(np.int8)
        edges = np.diff(at)
        runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        if runs.max() >= CLIP_RUN:
            return extreme, int(np.sum(ch == extreme))
    return None
