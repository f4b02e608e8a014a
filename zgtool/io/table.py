"""The one reader of delimited numeric tables (flight CSVs, foreign exports, stand and servo files).

Format: comma, semicolon, tab or runs of whitespace between fields, sniffed from the first lines
or given; a decimal comma is recognised when the separator is not a comma; an optional header
row; UTF-8 (a byte-order mark is dropped).

Columns: chosen by header name (exact, else the one name equal ignoring case) or by number
counted from 1 (column 1 is the first); a table without a header row has the names "1", "2",
... so both rules agree. An exact name wins over a number ("2" names a column called "2").
Duplicate header names are refused.

Cells: leading and trailing blanks are ignored; an empty cell or ``nan`` (any case) is a missing
value, refused where the caller requires the column; an infinite value (``inf``, ``1e999``) is
refused everywhere; anything else must be a decimal number. Refusals are one line naming the
file, the column and the 1-based data row (blank lines are not rows).

Speed: only the needed columns are parsed (``usecols``), straight to float64 (explicit dtypes)
by pandas' C engine, text columns to categories, so memory is about 8 bytes per needed cell; a
large file is parsed on every core (``table_chunks``); rows wider than the header are counted
on the raw bytes in another thread meanwhile (``table_fields``). Only when that parse fails is
the file re-read as text, in chunks, to name the first bad cell.

Messages never print file content, with one narrow exception that keeps them useful: a header
name or a bad cell is quoted when it is short text made of the characters column names use
(letters, digits, blanks, ``()[]/%^°·*+#.,_-``) *and* the file has the shape of a numeric table
(most cells of its first data row are numbers). Configuration or secret files do not have that
shape, so a vehicle file pointing at one (``stand_csv = "/proc/self/environ"``) gets a refusal
that quotes nothing from it.
"""

from __future__ import annotations

import re
import warnings
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

import numpy as np

from zgtool.errors import ZgtoolError, input_error
from zgtool.io import table_chunks as chunks
from zgtool.io.table_fields import WHITESPACE, scan_rows

# pandas (0.2 s to import) loads in the functions that parse: a warm vehicle load, which hits
# the stand-fit cache, never reads a table.
if TYPE_CHECKING:
    import pandas as pd

SEPARATORS = (",", ";", "\t", WHITESPACE)
_SNIFF_LINES = 20
_HEAD_BYTES = 1 << 16
_CHUNK_ROWS = 1 << 16
_NA_TOKENS = ["", "nan", "NaN", "NAN", "Nan"]      # the fast path's spelling of "missing"
_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$")
_SAFE_TEXT = re.compile(r"^[\w ()\[\]/%^°·*+#.,-]{1,40}$")
_SAFE_CELL_CHARS = 24


@dataclass(frozen=True)
class TableFormat:
    """How a table is written: ``separator`` (one of SEPARATORS), ``decimal`` ("." or ","),
    ``has_header``."""

    separator: str
    decimal: str
    has_header: bool


def sniff_format(path, text_head: str, separator: str | None = None,
                 header: bool | None = None) -> TableFormat:
    """Format from the first lines of a file; ``separator``/``header`` given override the guess.

    A separator is taken when it splits every sampled line into the same number (> 1) of
    fields (quoted text ignored); tab, semicolon and comma are tried in that order, then runs of
    whitespace. A header is present when the first line is not all numbers. A decimal comma is
    assumed when the separator is not a comma and the numbers use commas.
    """
    lines = [ln for ln in text_head.splitlines() if ln.strip()][:_SNIFF_LINES]
    if not lines:
        raise ZgtoolError(f"{path}: empty file")
    sep = separator if separator is not None else _sniff_separator(path, lines)
    first = [f.strip().strip('"') for f in _split(lines[0], sep)]
    has_header = header if header is not None else not all(_NUMBER.match(f) for f in first)
    body = lines[1:] if has_header else lines
    decimal = "."
    if sep != "," and body:
        cells = [c.strip().strip('"') for c in _split(body[0], sep)]
        if any("," in c for c in cells) and not any("." in c for c in cells):
            decimal = ","
    return TableFormat(sep, decimal, has_header)


def _sniff_separator(path, lines: list[str]) -> str:
    for cand in ("\t", ";", ","):
        counts = {_unquoted(ln).count(cand) for ln in lines}
        if len(counts) == 1 and counts.pop() > 0:
            return cand
    counts = {len(ln.split()) for ln in lines}
    if len(counts) == 1 and counts.pop() >= 2:
        return WHITESPACE
    # Ragged lines: take the separator every line has, so the parser names the odd row.
    for cand in ("\t", ";", ","):
        if all(cand in _unquoted(ln) for ln in lines):
            return cand
    raise ZgtoolError(f"{path}: cannot tell the column separator (tried tab, ';', ',', spaces); "
                      "every line should have the same number of fields")


def _unquoted(line: str) -> str:
    return re.sub(r'"[^"]*"', "", line)


def _split(line: str, sep: str) -> list[str]:
    return line.split() if sep == WHITESPACE else line.split(sep)


def _read_head(path: Path) -> str:
    try:
        with open(path, "rb") as fh:
            raw = fh.read(_HEAD_BYTES)
    except IsADirectoryError:
        raise ZgtoolError(f"{path}: is a directory, expected a table file") from None
    except FileNotFoundError:
        raise ZgtoolError(f"{path}: no such file") from None
    if b"\x00" in raw:
        raise ZgtoolError(f"{path}: not a text table (binary content)")
    if len(raw) == _HEAD_BYTES and b"\n" in raw:
        raw = raw[:raw.rindex(b"\n") + 1]          # never cut a UTF-8 character in two
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ZgtoolError(f"{path}: not a text file (UTF-8 expected)") from None


def shown(text: str, numeric_shape: bool, limit: int = 40) -> str | None:
    """``'text'`` when a message may quote it (module docstring), else None."""
    text = str(text)
    if numeric_shape and len(text) <= limit and _SAFE_TEXT.match(text):
        return f"'{text}'"
    return None


@dataclass(frozen=True, eq=False)
class TableFile:
    """An opened table: its format and column names; ``read`` parses the columns asked for."""

    path: Path
    format: TableFormat
    names: tuple[str, ...]
    numeric_shape: bool

    def label(self, index: int) -> str:
        """How a message names column ``index`` (0-based): its quoted name or its number."""
        if not self.format.has_header:
            return self.names[index]
        quoted = shown(self.names[index], self.numeric_shape)
        return quoted[1:-1] if quoted else f"column {index + 1}"

    def listing(self) -> str:
        n = len(self.names)
        if not self.format.has_header:
            return f"columns: 1 to {n}, no header row"
        if all(shown(c, self.numeric_shape) for c in self.names if c):
            return "columns: " + ", ".join(f"{i + 1}:'{c}'" for i, c in enumerate(self.names))
        return f"columns: 1 to {n}; header names not shown"

    def find(self, spec: str | int) -> int | None:
        """0-based index of the column named ``spec`` or numbered ``spec`` (from 1), else None."""
        spec = str(spec).strip()
        if spec in self.names:
            return self.names.index(spec)
        folded = [i for i, c in enumerate(self.names) if c.lower() == spec.lower()]
        if len(folded) == 1:
            return folded[0]
        if spec.isdigit() and 1 <= int(spec) <= len(self.names):
            return int(spec) - 1
        return None

    def column(self, spec: str | int, what: str = "", hint: str = "") -> int:
        """Like ``find``; a missing column is refused, naming ``spec`` and listing the columns."""
        index = self.find(spec)
        if index is not None:
            return index
        spec = str(spec).strip()
        kind = f"{what} column" if what else "column"
        number = (f"; column numbers count from 1 (1 to {len(self.names)})"
                  if spec.isdigit() else "")
        raise input_error(self.path, f"no such {kind} ({self.listing()}; {self.describe()}){number}{hint}",
                          field=spec)

    def describe(self) -> str:
        """How the file was read, e.g. "read as whitespace-separated, header row"."""
        fmt = self.format
        sep = {",": "comma", ";": "semicolon", "\t": "tab", WHITESPACE: "whitespace"}[fmt.separator]
        decimal = ", decimal comma" if fmt.decimal == "," else ""
        return f"read as {sep}-separated{decimal}, {'header row' if fmt.has_header else 'no header row'}"

    def read(self, columns: Iterable[int], *, allow_missing: Iterable[int] = (),
             text: Iterable[int] = (), row_offset: int = 0) -> "TableData":
        """Parse columns (0-based indices) to float64 arrays (``text`` ones to a
        ``pandas.Categorical`` of the cells as written; the slow path strips their blanks).

        ``allow_missing`` columns may hold missing values (NaN); in the others a missing value
        is refused. ``row_offset`` is added to the 1-based data row in messages (1 makes them
        count the header line).
        """
        cols = sorted(set(columns) | set(text))
        job = _Job(self, cols, frozenset(allow_missing), frozenset(text), row_offset)
        return job.run()


@dataclass(frozen=True, eq=False)
class TableData:
    """Parsed columns by 0-based index, ``n_rows`` data rows, and the file they came from."""

    table: TableFile
    values: Mapping[int, np.ndarray]
    n_rows: int

    def __getitem__(self, index: int) -> np.ndarray:
        return self.values[index]


def open_table(path, *, separator: str | None = None, header: bool | None = None) -> TableFile:
    """Open ``path``: sniff (or take) the format, read the header, refuse duplicate names."""
    path = Path(path)
    if separator is not None and separator not in SEPARATORS:
        raise ZgtoolError(f"{path}: unknown separator {separator!r} (use ',', ';', tab or whitespace)")
    head = _read_head(path)
    fmt = sniff_format(path, head, separator, header)
    lines = [ln for ln in head.splitlines() if ln.strip()]
    first = _first_row(path, fmt)
    names = tuple(first) if fmt.has_header else tuple(str(i + 1) for i in range(len(first)))
    body = lines[1:2] if fmt.has_header else lines[:1]
    if not body and len(head.encode("utf-8")) < _HEAD_BYTES - 4:
        raise ZgtoolError(f"{path}: no data rows")
    numeric_shape = bool(body) and _mostly_numbers(_split(body[0], fmt.separator), fmt.decimal)
    table = TableFile(path, fmt, names, numeric_shape)
    _refuse_duplicates(table)
    return table


def _first_row(path: Path, fmt: TableFormat) -> list[str]:
    import pandas as pd

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            row = pd.read_csv(path, sep=fmt.separator, header=None, nrows=1, dtype=str, na_filter=False,
                              encoding="utf-8-sig", skipinitialspace=True, index_col=False)
    except pd.errors.EmptyDataError:
        raise ZgtoolError(f"{path}: empty file") from None
    except (pd.errors.ParserError, ValueError) as exc:
        raise _parser_refusal(path, exc) from None
    return [str(c).strip() for c in row.iloc[0]]


def _mostly_numbers(cells: Sequence[str], decimal: str) -> bool:
    """More than half of the non-empty cells are numbers (empty cells: sensors not reporting)."""
    cells = [c for c in (c.strip().strip('"') for c in cells) if c]
    numbers = sum(bool(_NUMBER.match(c)) and (decimal == "," or "," not in c) for c in cells)
    return numbers * 2 > len(cells) > 0


def _refuse_duplicates(table: TableFile) -> None:
    seen: dict[str, int] = {}
    for i, name in enumerate(table.names):
        if name and name in seen:
            raise input_error(table.path, f"duplicate column name (columns {seen[name] + 1} and {i + 1}); "
                              "rename one so every column is named once", field=table.label(i))
        seen.setdefault(name, i)


def _parser_refusal(path: Path, exc: Exception) -> ZgtoolError:
    """The parser's complaint without any of the file's text (only its line or row number)."""
    message = str(exc)
    line = re.search(r"(?:line|row) (\d+)", message)
    where = f" near line {line.group(1)}" if line else ""
    if "EOF inside string" in message:
        return ZgtoolError(f"{path}: a quoted field is never closed{where}")
    if "Expected" in message and "fields" in message:
        return ZgtoolError(f"{path}: a row has more fields than the header{where}")
    return ZgtoolError(f"{path}: not a readable table{where}")


@dataclass
class _Job:
    table: TableFile
    cols: list[int]
    allow_missing: frozenset
    text: frozenset
    row_offset: int
    scan: Future | None = None       # the field count running beside the parser (table_fields)

    @property
    def path(self) -> Path:
        return self.table.path

    def options(self, fast: bool) -> dict:
        fmt = self.table.format
        # names= fixes the width at the header's; a row with more fields is refused by wide_row
        # (the parser only sees some of them, and none when only some columns are read).
        usecols = self.cols if len(self.cols) < len(self.table.names) else None
        # The fast path leaves leading blanks to the number parser (which skips them; the
        # option costs a quarter of the parse); a cell it then cannot read sends the file to the
        # slow path, which strips every cell.
        return dict(sep=fmt.separator, decimal=fmt.decimal, header=0 if fmt.has_header else None,
                    names=list(range(len(self.table.names))), usecols=usecols, index_col=False,
                    skipinitialspace=not fast or fmt.separator == WHITESPACE, encoding="utf-8-sig",
                    skip_blank_lines=True)

    def run(self) -> TableData:
        fmt = self.table.format
        with ThreadPoolExecutor(max_workers=1) as pool:
            # Fields are counted on the raw bytes while the parser reads the columns.
            self.scan = pool.submit(scan_rows, self.path, fmt, len(self.table.names))
            values = self.fast()
            if values is None:
                values = self.slow()
        n_rows = len(next(iter(values.values()))) if values else 0
        if n_rows == 0:
            raise ZgtoolError(f"{self.path}: no data rows")
        for index in self.cols:
            if index not in self.text:
                self.check_values(index, values[index], 0)
        return TableData(self.table, values, n_rows)

    def fast(self) -> dict[int, np.ndarray | pd.Categorical] | None:
        """Numbers parsed straight to float64 by pandas' C engine, text columns as categories
        (on every core for a large file, ``table_chunks``); None when a cell is not a plain
        number (the slow path names it)."""
        import pandas as pd

        opts = self.options(fast=True)
        opts.update(dtype={c: ("category" if c in self.text else np.float64) for c in self.cols},
                    keep_default_na=False, na_values={c: ([] if c in self.text else _NA_TOKENS) for c in self.cols})
        values = self.fast_parallel(opts)
        if values is not None:
            return values
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", pd.errors.ParserWarning)
                frame = pd.read_csv(self.path, **opts)
        except (pd.errors.ParserError, pd.errors.ParserWarning) as exc:
            raise self.parser_refusal(exc) from None
        except UnicodeDecodeError:
            raise ZgtoolError(f"{self.path}: not a text file (UTF-8 expected)") from None
        except (ValueError, TypeError, OverflowError, IndexError):
            return None                   # a cell that is not a plain number: the slow path names it
        # Views of the parsed block (no copy): FlightLog makes them read-only.
        values = {c: frame[c].array if c in self.text else frame[c].to_numpy(dtype=np.float64) for c in self.cols}
        self.refuse_wide_rows()
        return values

    def fast_parallel(self, opts: dict) -> dict[int, np.ndarray | pd.Categorical] | None:
        """The fast path on every core, kept only when no quoted field can span the cuts; None
        (the one-thread read decides) for a small file, a quoted one, or any failure."""
        import pandas as pd

        if self.table.format.separator == WHITESPACE or chunks.workers() < 2:
            return None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", pd.errors.ParserWarning)
                frames = chunks.read_parallel(self.path, opts, chunks.workers())
        except Exception:       # noqa: BLE001 -- the one-thread read re-reads it and names the problem
            return None
        if frames is None or self.scan.result().quoted:
            return None
        values = {c: chunks.join_column(frames, c, c in self.text) for c in self.cols}
        self.refuse_wide_rows()
        return values

    def parser_refusal(self, exc: Exception) -> ZgtoolError:
        import pandas as pd

        if isinstance(exc, pd.errors.ParserWarning) or "Expected" in str(exc):
            self.refuse_wide_rows()
        return _parser_refusal(self.path, exc)

    def refuse_wide_rows(self) -> None:
        """Refuse a row with more fields than the header (counted by ``table_fields.scan_rows``)."""
        try:
            row = self.scan.result().wide
        except UnicodeDecodeError:
            raise ZgtoolError(f"{self.path}: not a text file (UTF-8 expected)") from None
        if row is not None:
            than = "the header" if self.table.format.has_header else "the first row"
            raise input_error(self.path, f"more fields than {than} ({len(self.table.names)})",
                              row=self.row(row))

    def slow(self) -> dict[int, np.ndarray | pd.Categorical]:
        """Re-read as text, chunk by chunk, to name the first bad cell (or read odd spellings)."""
        import pandas as pd

        opts = self.options(fast=False)
        out: dict[int, list] = {c: [] for c in self.cols}
        start = 0
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", pd.errors.ParserWarning)
                for chunk in pd.read_csv(self.path, dtype=str, na_filter=False, chunksize=_CHUNK_ROWS, **opts):
                    for c in self.cols:
                        out[c].append(self.parse_chunk(c, chunk[c], start))
                    start += len(chunk)
        except (pd.errors.ParserError, pd.errors.ParserWarning) as exc:
            raise self.parser_refusal(exc) from None
        self.refuse_wide_rows()
        values = {c: (np.concatenate(v) if v else np.empty(0)) for c, v in out.items()}
        return {c: pd.Categorical(v) if c in self.text else v for c, v in values.items()}

    def parse_chunk(self, c: int, raw: pd.Series, start: int) -> np.ndarray:
        import pandas as pd

        text = raw.fillna("").astype(str).str.strip()
        if c in self.text:
            return text.to_numpy(dtype=object)
        if self.table.format.decimal == ",":
            text = text.str.replace(",", ".", regex=False)
        missing = ((text == "") | (text.str.lower() == "nan")).to_numpy()
        values = pd.to_numeric(text.where(~missing, "nan"), errors="coerce").to_numpy(dtype=np.float64)
        bad = np.flatnonzero(np.isnan(values) & ~missing)
        if bad.size:
            cell = shown(raw.iloc[bad[0]].strip(), self.table.numeric_shape, _SAFE_CELL_CHARS)
            what = f"not a number: {cell}" if cell else "not a number"
            raise input_error(self.path, what, field=self.table.label(c), row=self.row(start + bad[0]))
        self.check_values(c, values, start)
        return values

    def check_values(self, c: int, values: np.ndarray, start: int) -> None:
        bad = np.flatnonzero(np.isinf(values))
        if bad.size:
            raise input_error(self.path, "infinite value", field=self.table.label(c), row=self.row(start + bad[0]))
        if c not in self.allow_missing:
            bad = np.flatnonzero(np.isnan(values))
            if bad.size:
                raise input_error(self.path, "missing value (empty or NaN)", field=self.table.label(c),
                                  row=self.row(start + bad[0]))

    def row(self, index: int) -> int:
        return int(index) + 1 + self.row_offset


def read_columns(path, specs: Mapping[str, str | int], *, allow_missing: Iterable[str] = (),
                 separator: str | None = None, header: bool | None = None, what: Mapping[str, str] | None = None,
                 row_offset: int = 0) -> tuple[TableFile, dict[str, np.ndarray]]:
    """Open ``path`` and read the columns ``specs`` (key -> name or number from 1) as floats.

    Returns the table and ``{key: values}``; ``allow_missing`` keys may hold NaN.
    """
    table = open_table(path, separator=separator, header=header)
    index = {key: table.column(spec, (what or {}).get(key, "")) for key, spec in specs.items()}
    allow = set(allow_missing)
    required = {i for key, i in index.items() if key not in allow}
    data = table.read(index.values(), allow_missing=set(index.values()) - required, row_offset=row_offset)
    return table, {key: data[i] for key, i in index.items()}
