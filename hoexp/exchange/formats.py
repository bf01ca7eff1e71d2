"""Writers of one table in each export format: CSV text, MAT (v5) files, Parquet files.

Pure functions of a table (columns of equal length) and its description; the layout of a whole
export (which file goes where, the index) is :mod:`hoexp.exchange.export`. Every writer writes
to a hidden temporary file next to the target and then links it into place, so a target is never
overwritten and a killed export never leaves a half-written file under a final name.
See ``docs/export.md`` for the formats as a reader sees them.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hoexp.errors import FaultError, HoexpError

__all__ = [
    "ExportError",
    "csv_cell",
    "jsonable",
    "matlab_name",
    "matlab_value",
    "publish",
    "write_csv",
    "write_json",
    "write_mat",
    "write_parquet",
]

MAX_EXACT_INT = 2**53
"""Largest integer magnitude a double holds exactly; larger integers go to MAT files as int64."""


class ExportError(HoexpError):
    """An export that cannot be written (target exists, folder not writable, disk full)."""


class ExportFault(ExportError, FaultError):
    """An export file whose writing failed (folder not creatable, disk full): a fault, not a refusal."""


def publish(path: Path, write: Callable[[Path], None]) -> Path:
    """Write a new file with `write(tmp)` and move it to `path`, never replacing a file.

    Parameters
    ----------
    path : Path
        The target; its folder is created if missing.
    write : callable
        Writes the complete file to the temporary path it is given.

    Returns
    -------
    Path
        `path`.

    Raises
    ------
    ExportError
        If `path` exists (nothing is replaced) or the file cannot be written; no temporary file
        is left behind.
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:  # a file where a folder should be, no permission ...
        raise ExportFault(f"cannot create the folder {path.parent}: {err.strerror or err}") from None
    try:
        if path.exists():
            raise FileExistsError
        write(tmp)
        _fsync(tmp)  # the content is on disk before a name points at it
        try:
            os.link(tmp, path)  # atomic, and fails if the target exists
        except FileExistsError:
            raise
        except OSError:  # a file system without hard links: copy into a file opened exclusively
            _copy_exclusive(tmp, path)
        _fsync(path.parent)
    except FileExistsError:
        raise ExportError(
            f"{path} exists; an export never overwrites a file (remove it or choose another --out)"
        ) from None
    except OSError as err:
        raise ExportFault(f"cannot write {path}: {err.strerror or err}") from None
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot sync a folder
        if not path.is_dir():
            raise
    finally:
        os.close(fd)


def _copy_exclusive(src_path: Path, path: Path) -> None:
    """Copy into a new file; a failed copy leaves no partial file under the final name."""
    with open(path, "xb") as dst:  # FileExistsError if it is there: nothing of it is touched
        try:
            with open(src_path, "rb") as src:
                shutil.copyfileobj(src, dst)
            dst.flush()
            os.fsync(dst.fileno())
        except BaseException:
            path.unlink(missing_ok=True)
            raise


def jsonable(value: Any) -> Any:
    """`value` as plain JSON types: numpy scalars unwrapped, non-finite floats as None, others by `str`."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return str(value)


def write_json(path: Path, data: Any) -> Path:
    """Write `data` as strict JSON (UTF-8, indented; NaN and infinities as null) to a new file."""
    text = json.dumps(jsonable(data), indent=1, ensure_ascii=False, allow_nan=False) + "\n"
    return publish(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


# ---------------------------------------------------------------------------------------- CSV


def _float_text(value: float) -> str:
    if math.isfinite(value):
        return repr(value)  # the shortest text that reads back to the same double
    return "NaN" if math.isnan(value) else ("Inf" if value > 0 else "-Inf")


def csv_cell(value: Any) -> str:
    """One CSV field: floats exact (shortest round-trip text; ``NaN``, ``Inf``, ``-Inf``),
    booleans ``1``/``0``, None empty, the rest by `str`."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (float, np.floating)):
        return _float_text(float(value))
    return str(value)


def _column_text(values: np.ndarray) -> list[str]:
    kind = values.dtype.kind
    if kind == "f":
        values = values.astype(np.float64, copy=False)
        texts = list(map(repr, values.tolist()))  # repr: the shortest text that reads back exactly
        for i in np.flatnonzero(~np.isfinite(values)).tolist():
            texts[i] = _float_text(values[i])
        return texts
    if kind == "b":
        return ["1" if v else "0" for v in values.tolist()]
    return [csv_cell(v) for v in values.tolist()]


def write_csv(path: Path, columns: Mapping[str, Any], n_rows: int | None = None) -> Path:
    """Write a table as CSV: one header row of column names, then one row per sample.

    Parameters
    ----------
    path : Path
        The new file (UTF-8, ``\\n`` line ends, fields quoted only where needed).
    columns : mapping of str to array-like
        Columns of equal length, written left to right in mapping order; see :func:`csv_cell`.
    n_rows : int, optional
        The row count, needed only when there are no columns.
    """
    arrays = [np.asarray(values) for values in columns.values()]
    texts = [_column_text(values) for values in arrays]
    numeric = all(values.dtype.kind in "fbiu" for values in arrays)  # no field needs quoting

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            out = csv.writer(fh, lineterminator="\n")
            out.writerow(columns.keys())
            if numeric and texts:
                fh.writelines(line + "\n" for line in map(",".join, zip(*texts)))
            else:
                out.writerows(zip(*texts) if texts else [()] * (n_rows or 0))

    return publish(path, write)


# ---------------------------------------------------------------------------------------- MAT

_INVALID = re.compile(r"[^A-Za-z0-9_]")


def matlab_name(name: str, taken: set[str] | None = None) -> str:
    """A valid MATLAB identifier for `name` (letters, digits, underscore; a letter first; at most
    63 characters), unique among `taken` (which it is added to).

    Characters outside ``[A-Za-z0-9_]`` become ``_``; a name not starting with a letter gets an
    ``x`` in front; a name already taken gets ``_2``, ``_3`` ... Every hoexp signal, metadata and
    event key is already valid and stays as it is.
    """
    base = _INVALID.sub("_", name)
    if not base[:1].isascii() or not base[:1].isalpha():
        base = "x" + base
    base = base[:63]
    out, n = base, 1
    while taken is not None and out in taken:
        n += 1
        out = f"{base[: 63 - len(str(n)) - 1]}_{n}"
    if taken is not None:
        taken.add(out)
    return out


def matlab_value(value: Any) -> Any:
    """`value` as something :func:`scipy.io.savemat` writes the way MATLAB expects.

    str -> char; bool -> logical; float -> double; int -> double when exact (magnitude up to
    2**53), else int64 (the 64-bit seed), else its decimal text; None -> ``[]`` (0x0 double, as
    MATLAB's ``jsondecode`` gives for null); dict -> struct (keys made valid by
    :func:`matlab_name`); list -> column cell; numpy arrays as they are.
    """
    if value is None:
        return np.zeros((0, 0))
    if isinstance(value, (bool, np.bool_, str, np.ndarray)):
        return value
    if isinstance(value, (int, np.integer)):
        value = int(value)
        if abs(value) <= MAX_EXACT_INT:
            return float(value)
        return np.int64(value) if -(2**63) <= value < 2**63 else str(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, Mapping):
        return matlab_struct(value)
    if isinstance(value, (list, tuple)):
        return matlab_cell([matlab_value(v) for v in value])
    return str(value)


def matlab_struct(mapping: Mapping[str, Any]) -> dict[str, Any]:
    """A dict whose keys are valid, unique MATLAB field names and whose values are :func:`matlab_value`."""
    taken: set[str] = set()
    return {matlab_name(str(k), taken): matlab_value(v) for k, v in mapping.items()}


def matlab_cell(items: list[Any]) -> np.ndarray:
    """A column cell array (n x 1 object array) of already converted items."""
    cell = np.empty((len(items), 1), dtype=object)
    for i, item in enumerate(items):
        cell[i, 0] = item
    return cell


def matlab_column(values: np.ndarray) -> np.ndarray:
    """A signal as a MATLAB column: float -> double, bool -> logical, int -> int64, text -> cell."""
    values = np.asarray(values)
    if values.dtype.kind in "fbi":
        return values.reshape(-1, 1)
    if values.dtype.kind == "u":
        return values.astype(np.uint64).reshape(-1, 1)
    return matlab_cell([str(v) for v in values.tolist()])


def write_mat(path: Path, variables: Mapping[str, Any]) -> Path:
    """Write variables (already MATLAB-shaped, see :func:`matlab_value`) to a MAT v5 file.

    Level 5 MAT file, zlib-compressed, long field names (63 characters): read by MATLAB
    (``load``), Octave and ``scipy.io.loadmat``.
    """
    from scipy.io import savemat

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            savemat(fh, dict(variables), format="5", long_field_names=True, do_compression=True, oned_as="column")

    return publish(path, write)


# ------------------------------------------------------------------------------------ Parquet

PARQUET_COMPRESSION = "zstd"
"""Parquet column compression: zstd, smaller than snappy and as fast here (docs/export.md); every
current Parquet reader (pyarrow, pandas, R arrow, DuckDB, Spark) reads it."""


def write_parquet(
    path: Path,
    columns: Mapping[str, Any],
    field_metadata: Mapping[str, Mapping[str, str]],
    table_metadata: Mapping[str, Any],
    types: Mapping[str, str] | None = None,
) -> Path:
    """Write a table as a Parquet file (needs pyarrow, the ``data`` extra).

    Parameters
    ----------
    path : Path
        The new file.
    columns : mapping of str to array-like
        The columns, each keeping its type (float64, int64, bool, str; None in a list is null).
    field_metadata : mapping of str to mapping
        Per column, string pairs stored in the field's metadata (e.g. ``unit``, ``label``).
    table_metadata : mapping
        Stored in the schema metadata under the key ``hoexp`` as JSON text (strict JSON).
    types : mapping of str to str, optional
        Column types for list columns (``str``, ``int``, ``float``, ``bool``), so that a column of
        only missing values still gets its type; arrays keep their own.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow_types = {"str": pa.string(), "int": pa.int64(), "float": pa.float64(), "bool": pa.bool_()}
    fields, arrays = [], []
    for name, values in columns.items():
        if isinstance(values, list):
            array = pa.array(values, type=arrow_types[types[name]] if types and name in types else None)
        else:
            array = pa.array(np.asarray(values))
        meta = {k: str(v) for k, v in field_metadata.get(name, {}).items()}
        fields.append(pa.field(name, array.type, metadata=meta or None))
        arrays.append(array)
    text = json.dumps(jsonable(table_metadata), ensure_ascii=False, allow_nan=False)
    schema = pa.schema(fields, metadata={"hoexp": text})
    table = pa.Table.from_arrays(arrays, schema=schema)
    return publish(path, lambda tmp: pq.write_table(table, tmp, compression=PARQUET_COMPRESSION))
