"""Foreign tables: format detection and the column readers of CSV, MAT and Parquet files.

:func:`read_columns` reads the named columns of one table as float vectors, with their units
where the file states them; :func:`hoexp.exchange.foreign.load_run` builds a run from them. Every
problem is a :class:`ForeignDataError` that names the file and, for a missing column, the
columns the file has.

Formats (chosen by the file name's ending; with ``sniff=True`` any other file by its content):

* ``.csv`` / ``.tsv`` (and any text file with ``sniff``): a header row of names, optionally a units row right under it
  (a row none of whose cells is a number, e.g. ``s,deg,deg,deg``), then one row per sample.
  Delimiter ``,`` ``;`` tab or white space (from the header row); lines starting with ``#``
  are comments; decimal points only (no decimal commas).
* ``.mat`` (MATLAB v4-v7, :func:`scipy.io.loadmat`): the columns are variables holding vectors
  (n x 1 or 1 x n), or fields of a 1 x 1 struct (``s.stick`` may be named ``stick`` or
  ``s.stick``). v7.3 files (HDF5) are refused with the fix (``save(..., '-v7')``).
* ``.parquet`` / ``.pq`` (pyarrow, the extra ``data``): numeric columns; a field's ``unit`` /
  ``units`` metadata is read as its unit.

See ``docs/foreign-data.md``.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

from hoexp.errors import HoexpError

__all__ = ["TABLE_SUFFIXES", "ForeignDataError", "detect_format", "read_columns"]

TABLE_SUFFIXES = {".csv": "csv", ".tsv": "csv", ".mat": "mat", ".parquet": "parquet", ".pq": "parquet"}
"""File endings read as foreign tables, and their format (any other file only with ``sniff``)."""

_MAT_META = ("__header__", "__version__", "__globals__")


class ForeignDataError(HoexpError):
    """A foreign table that cannot be analysed; ``str(err)`` names the file and the problem."""


def detect_format(path: Path, *, sniff: bool = False) -> str:
    """``csv``, ``mat`` or ``parquet`` from the file name's ending (``sniff``: from the content)."""
    fmt = TABLE_SUFFIXES.get(path.suffix.lower())
    if fmt:
        return fmt
    if not sniff:
        raise ForeignDataError(
            f"{path}: unknown format {path.suffix or '(no ending)'!r}; known: .mcap recordings and the tables "
            + ", ".join(sorted(TABLE_SUFFIXES))
            + " (give --u/--e/--x/--time/--fs to read a file of another name as a table)"
        )
    try:
        with open(path, "rb") as fh:
            head = fh.read(128)
    except OSError as exc:
        raise ForeignDataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if head.startswith(b"PAR1"):
        return "parquet"
    if head.startswith(b"MATLAB") or head[:4] in (b"\0\0\0\0", b"\x00\x00\x03\xe8"):
        return "mat"
    if b"\0" in head:
        raise ForeignDataError(
            f"{path}: a binary file that is neither MAT nor Parquet; known tables: CSV, MAT, Parquet"
        )
    return "csv"


MAX_TABLE_BYTES = 512 * 2**20
"""Largest table file read (reading holds a few times its size in memory): 512 MiB, about an hour of
twenty columns at 1 kHz as CSV."""


def read_columns(path, names, *, optional=(), sniff: bool = False):
    """Read the named columns of a table.

    Parameters
    ----------
    path : path-like
    names : sequence of str
        Columns that must exist.
    optional : sequence of str
        Columns read if they exist.
    sniff : bool
        Detect the format of a file with an unknown ending from its content.

    Returns
    -------
    fmt : str
    columns : dict name -> (n,) float ndarray
    units : dict name -> str or None
    available : list of str
        Every column name of the file.

    Raises
    ------
    ForeignDataError
        Naming the file, the missing column and the columns that exist, the format problem, or
        a file larger than :data:`MAX_TABLE_BYTES`.
    """
    path = Path(path)
    if not path.is_file():
        raise ForeignDataError(f"{path}: no such file")
    size = path.stat().st_size
    if size > MAX_TABLE_BYTES:
        raise ForeignDataError(
            f"{path}: {size / 2**20:.0f} MiB, more than the {MAX_TABLE_BYTES // 2**20} MiB a table may have; "
            "save each run in its own file (and only the columns needed)"
        )
    fmt = detect_format(path, sniff=sniff)
    reader = {"csv": _read_csv, "mat": _read_mat, "parquet": _read_parquet}[fmt]
    cols, units, available = reader(path, list(names), list(optional))
    return fmt, cols, units, available


def _missing(path, fmt, name, available) -> ForeignDataError:
    shown = ", ".join(available[:40]) + (f", ... ({len(available)} in all)" if len(available) > 40 else "")
    close = [a for a in available if name.lower() in (a.lower(), a.rsplit(".", 1)[-1].lower())]
    hint = f" (did you mean {close[0]!r}? names are case-sensitive)" if close else ""
    return ForeignDataError(
        f"{path}: no column {name!r} in this {fmt.upper()} file{hint}; columns: {shown or '(none)'}"
    )


def _split_row(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return [c.strip() for c in next(csv.reader([line], delimiter=delimiter))]


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _read_csv(path: Path, names, optional):
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise ForeignDataError(f"{path}: not a text (UTF-8) CSV file") from None
    except OSError as exc:
        raise ForeignDataError(f"{path}: cannot read ({exc.strerror or exc})") from None
    lines = text.splitlines()
    body = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise ForeignDataError(f"{path}: empty CSV file (no header row)")
    header_line, header = body[0]
    delimiter = "\t" if "\t" in header else ";" if ";" in header else "," if "," in header else None
    available = [c.strip().strip('"').strip("'") for c in _split_row(header, delimiter)]
    if all(_is_number(c) for c in available if c):
        raise ForeignDataError(
            f"{path}: line {header_line} holds numbers; the first row must name the columns (e.g. time,u,e,x)"
        )
    index = {}
    for i, name in enumerate(available):
        index.setdefault(name, i)
    for name in names:
        if name not in index:
            raise _missing(path, "csv", name, available)
    wanted = list(dict.fromkeys(list(names) + [o for o in optional if o in index]))
    rows = body[1:]
    units = {n: None for n in wanted}
    if rows:
        cells = _split_row(rows[0][1], delimiter)
        if cells and not any(_is_number(c) for c in cells if c.strip()):
            for n in wanted:  # a units row: "s,deg,deg,deg" or "[s],[deg],..."
                j = index[n]
                units[n] = cells[j].strip().strip("[]()") or None if j < len(cells) else None
            rows = rows[1:]
    if not rows:
        raise ForeignDataError(f"{path}: the CSV file has a header but no data rows")
    usecols = [index[n] for n in wanted]
    try:
        data = np.loadtxt(
            io.StringIO("\n".join(r[1] for r in rows)),
            delimiter=delimiter,
            usecols=usecols,
            ndmin=2,
            dtype=float,
            quotechar='"',
        )
    except ValueError as exc:
        raise ForeignDataError(_csv_problem(path, exc, rows, wanted, usecols, delimiter)) from None
    return {n: data[:, k].copy() for k, n in enumerate(wanted)}, units, available


def _csv_problem(path, exc, rows, wanted, usecols, delimiter) -> str:
    """A loadtxt error as a message that names the line and the column."""
    msg = str(exc)
    m = re.search(r"could not convert string '(.*)' to float64 at row (\d+), column (\d+)", msg)
    if m:
        row, col = int(m.group(2)), int(m.group(3)) - 1
        line = rows[row][0] if row < len(rows) else "?"
        name = wanted[usecols.index(col)] if col in usecols else f"#{col + 1}"
        value = m.group(1)
        hint = " (decimal commas are not read; use points)" if re.fullmatch(r"-?\d+,\d+", value) else ""
        what = "an empty cell" if value.strip() == "" else f"{value!r} is not a number"
        return f"{path}: line {line}, column {name!r}: {what}{hint}"
    m = re.search(r"row (\d+)", msg)
    if m and int(m.group(1)) < len(rows):
        line, text = rows[int(m.group(1))]
        n_cells = len(_split_row(text, delimiter))
        return f"{path}: line {line} has {n_cells} cells, fewer than the header's columns ({msg})"
    return f"{path}: cannot read the CSV data ({msg})"


def _mat_vector(path, name, value):
    if isinstance(value, dict):
        raise ForeignDataError(f"{path}: {name!r} is a struct; name one of its fields ({', '.join(value)})")
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ForeignDataError(f"{path}: variable {name!r} is not numeric (MATLAB class {arr.dtype})")
    if arr.ndim > 1 and sum(s > 1 for s in arr.shape) > 1:
        raise ForeignDataError(
            f"{path}: variable {name!r} is a {' x '.join(map(str, arr.shape))} matrix; give each signal as a vector"
        )
    return arr.astype(float).ravel()


def _read_mat(path: Path, names, optional):
    from scipy import io as sio

    try:
        data = sio.loadmat(str(path), simplify_cells=True)
    except NotImplementedError:
        raise ForeignDataError(
            f"{path}: a MATLAB v7.3 (HDF5) file, which is not read; save it as v7: save(file, ..., '-v7')"
        ) from None
    except (ValueError, TypeError, OSError) as exc:
        raise ForeignDataError(f"{path}: not a readable MAT file ({exc})") from None
    top = {k: v for k, v in data.items() if k not in _MAT_META}
    fields = {}  # "s.field" -> value, and bare field names if unambiguous
    for k, v in top.items():
        if isinstance(v, dict):
            for f, fv in v.items():
                fields[f"{k}.{f}"] = fv
    bare: dict[str, list[str]] = {}
    for full in fields:
        bare.setdefault(full.split(".", 1)[1], []).append(full)
    available = [k for k, v in top.items() if not isinstance(v, dict)] + list(fields)

    def lookup(name):
        if name in top and not isinstance(top[name], dict):
            return top[name]
        if name in fields:
            return fields[name]
        if name in bare:
            if len(bare[name]) > 1:
                raise ForeignDataError(
                    f"{path}: {name!r} is a field of several structs ({', '.join(bare[name])}); name one"
                )
            return fields[bare[name][0]]
        return None

    cols = {}
    for name in list(names) + list(optional):
        v = lookup(name)
        if v is None:
            if name in names:
                raise _missing(path, "mat", name, available)
            continue
        cols[name] = _mat_vector(path, name, v)
    return cols, {n: None for n in cols}, available


def _read_parquet(path: Path, names, optional):
    try:
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq
    except ImportError:
        raise ForeignDataError(
            f"{path}: reading Parquet needs pyarrow, the optional part 'data': pip install 'hoexp[data]'"
        ) from None
    try:
        schema = pq.read_schema(str(path))
    except (OSError, pa.ArrowException) as exc:
        raise ForeignDataError(f"{path}: not a readable Parquet file ({exc})") from None
    available = list(schema.names)
    for name in names:
        if name not in available:
            raise _missing(path, "parquet", name, available)
    wanted = list(dict.fromkeys(list(names) + [o for o in optional if o in available]))
    try:
        table = pq.read_table(str(path), columns=wanted)
    except (OSError, pa.ArrowException) as exc:
        raise ForeignDataError(f"{path}: cannot read the Parquet data ({exc})") from None
    cols, units = {}, {}
    for name in wanted:
        col = table.column(name)
        try:
            cols[name] = np.asarray(pc.cast(col, pa.float64()).to_numpy(zero_copy_only=False), dtype=float)
        except (pa.ArrowException, TypeError, ValueError):
            raise ForeignDataError(f"{path}: column {name!r} is not numeric ({col.type})") from None
        md = schema.field(name).metadata or {}
        unit = md.get(b"unit") or md.get(b"units")
        units[name] = unit.decode("utf-8", "replace") if unit else None
    return cols, units, available
