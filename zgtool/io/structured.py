"""Read a TOML or JSON input file (vehicle, dispersions, gains) or refuse it in one line.

Both formats are UTF-8 text by their specifications (TOML 1.0 "Spec"; RFC 8259 sec. 8.1), so a
file that does not decode (binary, Latin-1, UTF-16) is refused with the byte where decoding
stopped; nesting deep enough to exhaust the parser's recursion is refused too. Messages never
quote the file's content.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from zgtool.errors import ZgtoolError

#: Deeper than any zgtool file needs (a vehicle is two levels); refused before the parser recurses.
MAX_NESTING = 32


def _text(path: Path, what: str) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ZgtoolError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise ZgtoolError(f"{path}: is a folder, expected a {what}") from None
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise ZgtoolError(f"{path}: byte 0: UTF-16 text (a byte-order mark); a {what} is UTF-8")
    nul = data.find(b"\x00")
    if nul >= 0:
        raise ZgtoolError(f"{path}: byte {nul}: a NUL byte: a binary file, not a {what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ZgtoolError(f"{path}: byte {exc.start}: not UTF-8 text (a {what} is UTF-8)") from None


def _check_json_depth(path: Path, text: str) -> None:
    """Bracket depth outside strings: the nesting json.loads would recurse into."""
    depth, in_string, escaped = 0, False, False
    for char in text:
        if in_string:
            in_string = escaped or char != '"'
            escaped = not escaped and char == "\\"
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            if depth > MAX_NESTING:
                raise ZgtoolError(f"{path}: nested deeper than {MAX_NESTING} levels")
        elif char in "]}":
            depth -= 1


def read_toml(path: str | Path, what: str) -> dict:
    path = Path(path)
    text = _text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ZgtoolError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ZgtoolError(f"{path}: nested too deeply") from None


def read_json(path: str | Path, what: str):
    path = Path(path)
    text = _text(path, what)
    _check_json_depth(path, text)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ZgtoolError(f"{path}: line {exc.lineno}: not valid JSON: {exc.msg}") from None
    except RecursionError:
        raise ZgtoolError(f"{path}: nested too deeply") from None


def refuse_unknown_keys(where: str, table: dict, known) -> None:
    """Unknown keys are refused, not ignored: a typo would silently leave a default in force."""
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise ZgtoolError(f"{where} {unknown[0]}: unknown key; known: {', '.join(known)}")
