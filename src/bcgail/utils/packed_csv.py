"""CSV tables packed by column, for the run archives committed beside reports.

An archived run's ``metrics.csv`` is most of a report's size: a long Key-Door run logs
14,648 rows of 21 columns, most of them float32 losses written out as 17-digit float64
text. Packed, each column is one array in an ``.npz`` (deflated): integers as int64,
floats as float32 where every value is a float32 widened (exact), float64 otherwise, and
text as text. Empty cells are a mask. A number column is stored byte-shuffled (all first
bytes, then all second bytes, ...: the shuffle filter of HDF5 and Blosc), which puts the
bytes that hardly change from row to row side by side, and the archive is a zip of
``.npy`` members compressed with LZMA, which :func:`numpy.load` reads. Unpacking gives back
the file's text byte for byte, save for the timing columns a caller names, which are
kept to float32 precision: :func:`pack_csv` checks that before it returns, so a table it
cannot keep so is an error, never a silent loss.

``X.csv`` packs to ``X.npz`` beside it (:func:`packed_path`); readers
(:func:`bcgail.metrics.read_metrics`) take the ``.csv`` path and read whichever is there.
"""

from __future__ import annotations

import csv
import io
import re
import zipfile
from collections.abc import Collection
from pathlib import Path

import numpy as np

_INT = re.compile(r"-?[0-9]+")
# The archive's members: the header, the row count, each column's dtype, the line end,
# the empty-cell mask, every number column's shuffled bytes one after another (one member,
# so that the zip's per-member overhead is paid once), and any text column as text{j}.
_HEADER, _ROWS, _DTYPES, _NEWLINE = "header", "rows", "dtypes", "newline"
_EMPTY, _NUMBERS = "empty", "numbers"


def packed_path(csv_path: Path) -> Path:
    """Where ``X.csv`` is kept packed: ``X.npz``."""
    return csv_path.with_suffix(".npz")


def pack_csv(text: str, approximate: Collection[str] = ()) -> bytes:
    """The ``.npz`` bytes of a CSV table's text (header line first; lines end as the
    header's does, ``\\r\\n`` as :mod:`csv` writes by default, or ``\\n``).

    The number columns named in ``approximate`` (timings, say: noise in their last digits)
    are kept as float32, 7 significant digits; every other cell exactly. Raises ValueError
    if unpacking would not give ``text`` back so (byte for byte where ``approximate``
    names no column of the table).
    """
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if not rows:
        raise ValueError("an empty table has no header to pack")
    header, body = rows[0], rows[1:]
    if any(len(r) != len(header) for r in body):
        raise ValueError("rows of unequal length cannot be packed by column")
    newline = "\r\n" if text.split("\n", 1)[0].endswith("\r") else "\n"
    if _render(rows, newline) != text:
        raise ValueError("the table is not written as the csv module writes it; keep it "
                         "as CSV")
    rounded = [j for j, name in enumerate(header) if name in approximate]
    for row in body:
        for j in rounded:
            if row[j]:
                row[j] = repr(float(np.float32(float(row[j]))))
    arrays: dict[str, np.ndarray] = {_HEADER: np.array(header, dtype=str),
                                     _ROWS: np.array(len(body)), _NEWLINE: np.array(newline)}
    empty = np.zeros((len(body), len(header)), dtype=bool)
    dtypes, numbers = [], []
    for j in range(len(header)):
        cells = [r[j] for r in body]
        empty[:, j] = [c == "" for c in cells]
        column = _column(cells)
        dtypes.append(column.dtype.str)
        if column.dtype.kind in "if":
            numbers.append(_shuffle(column).reshape(-1))
        else:
            arrays[f"text{j}"] = column
    arrays[_DTYPES] = np.array(dtypes, dtype=str)
    arrays[_NUMBERS] = np.concatenate(numbers) if numbers else np.zeros(0, np.uint8)
    arrays[_EMPTY] = np.packbits(empty, axis=None)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_LZMA) as archive:
        for name, array in arrays.items():
            with archive.open(f"{name}.npy", "w") as member:
                np.lib.format.write_array(member, array, allow_pickle=False)
    packed = buffer.getvalue()
    if unpack_csv(packed) != _render(rows, newline):
        raise ValueError("the table does not survive packing exactly; keep it as CSV")
    return packed


def _render(rows: list[list[str]], newline: str) -> str:
    out = io.StringIO(newline="")
    csv.writer(out, lineterminator=newline).writerows(rows)
    return out.getvalue()


def _shuffle(column: np.ndarray) -> np.ndarray:
    """The column's bytes as ``(itemsize, rows)`` uint8: byte k of every value in row k."""
    return np.ascontiguousarray(column.view(np.uint8).reshape(len(column), column.itemsize).T)


def _unshuffle(data: np.ndarray, dtype: np.dtype) -> np.ndarray:
    return np.ascontiguousarray(data.T).view(np.dtype(dtype)).reshape(-1)


def _column(cells: list[str]) -> np.ndarray:
    """The narrowest exact array for one column's cells ('' stands for an empty cell)."""
    filled = [c for c in cells if c != ""]
    if all(_INT.fullmatch(c) for c in filled):
        return np.array([int(c) if c else 0 for c in cells], dtype=np.int64)
    try:
        wide = np.array([float(c) if c else 0.0 for c in cells], dtype=np.float64)
    except ValueError:
        return np.array(cells, dtype=str)
    if not all(repr(float(v)) == c for v, c in zip(wide, cells) if c):
        return np.array(cells, dtype=str)  # numbers written in another form: keep the text
    narrow = wide.astype(np.float32)
    return narrow if np.array_equal(narrow.astype(np.float64), wide, equal_nan=True) else wide


def unpack_csv(data: bytes | Path) -> str:
    """The CSV text a :func:`pack_csv` archive (bytes, or a file) holds."""
    source = io.BytesIO(data) if isinstance(data, bytes) else data
    with np.load(source, allow_pickle=False) as z:
        header = [str(h) for h in z[_HEADER]]
        newline = str(z[_NEWLINE])
        dtypes = [np.dtype(str(d)) for d in z[_DTYPES]]
        numbers = z[_NUMBERS]
        n = int(z[_ROWS])
        columns, offset = [], 0
        for j, d in enumerate(dtypes):
            if d.kind in "if":
                columns.append(_unshuffle(numbers[offset:offset + n * d.itemsize]
                                          .reshape(d.itemsize, n), d))
                offset += n * d.itemsize
            else:
                columns.append(z[f"text{j}"])
        empty = np.unpackbits(z[_EMPTY], count=n * len(header)).reshape(n, len(header))
    cells = [[_cell(col, i, empty[i, j]) for j, col in enumerate(columns)] for i in range(n)]
    return _render([header, *cells], newline)


def _cell(column: np.ndarray, i: int, empty: bool) -> str:
    if empty:
        return ""
    value = column[i]
    if column.dtype.kind == "f":
        return repr(float(value))
    return str(value)
