"""
A sweep's results: one row per run, written as the chunks finish, in CSV and Parquet.

``results.csv`` is the journal: every finished chunk's rows are appended in one write, flushed
and fsynced before the next chunk is taken, so a sweep killed at any moment (``kill -9``, a
power cut after the fsync) keeps every row it finished. Floats are written with ``repr``, which
reads back bit for bit. ``results.parquet`` is rewritten from the journal every
``parquet_every`` chunks and when the sweep ends, through a temporary file and an atomic
rename, so it is always a complete, readable table (at most a few chunks behind while a sweep
runs). :func:`done_indices` is what ``--resume`` skips: a row that failed is done too (its
error is recorded; it is not retried forever). A row cut short by a kill (a partial last
line) is dropped on resume and its point runs again.
"""

import csv
import io
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

CSV_NAME = 'results.csv'
PARQUET_NAME = 'results.parquet'
# Columns that hold text; ``index`` is an integer; every other column is a float (or empty).
STRING_COLUMNS = frozenset({'gait', 'git_commit', 'error'})
INTEGER_COLUMNS = frozenset({'index'})
# Chunks between two Parquet rewrites while a sweep runs.
PARQUET_EVERY = 20


def _cell(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _parse(column: str, text: str) -> Any:
    if column in STRING_COLUMNS:
        return text
    if text == '':
        return None
    if column in INTEGER_COLUMNS:
        return int(text)
    return float(text)


def _read_csv(path: Path) -> tuple[list[str] | None, list[dict[str, Any]], int]:
    """Return (header, rows, bytes of complete lines) of a journal, a partial line left out."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None, [], 0
    except OSError as exc:
        raise ValueError(f'{path}: cannot read ({exc.strerror or exc})') from None
    end = data.rfind(b'\n') + 1
    try:
        text = data[:end].decode()
    except UnicodeDecodeError:
        raise ValueError(f'{path}: not a results file (not UTF-8 text)') from None
    reader = csv.reader(io.StringIO(text, newline=''))
    header = next(reader, None)
    if header is None:
        return None, [], 0
    rows, seen = [], set()
    for fields in reader:
        if len(fields) != len(header):
            continue
        try:
            row = {c: _parse(c, v) for c, v in zip(header, fields)}
        except ValueError:
            continue
        if row.get('index') is None or row['index'] in seen:
            continue
        seen.add(row['index'])
        rows.append(row)
    return header, rows, end


def done_indices(out_dir: str | Path) -> set[int]:
    """Return the indices of the rows already in ``out_dir``'s journal (finished or failed)."""
    _, rows, _ = _read_csv(Path(out_dir) / CSV_NAME)
    return {int(r['index']) for r in rows}


def read_results(out_dir: str | Path) -> list[dict[str, Any]]:
    """
    Return the rows of ``out_dir``'s journal sorted by index (plain dicts, no pandas).

    ``index`` is an int, ``gait``, ``git_commit`` and ``error`` strings, the rest floats or
    None.
    """
    _, rows, _ = _read_csv(Path(out_dir) / CSV_NAME)
    return sorted(rows, key=lambda r: r['index'])


def to_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]):
    """
    Return the rows as a pyarrow Table, the columns in order.

    ``index`` is int64, the text columns strings, every other float64 (a missing value, e.g. a
    failed row's metric, null).
    """
    import pyarrow as pa
    arrays, fields = [], []
    for c in columns:
        values = [r.get(c) for r in rows]
        if c in STRING_COLUMNS:
            kind = pa.string()
            values = ['' if v is None else str(v) for v in values]
        elif c in INTEGER_COLUMNS:
            kind = pa.int64()
        else:
            kind = pa.float64()
            values = [None if v is None else float(v) for v in values]
        arrays.append(pa.array(values, type=kind))
        fields.append(pa.field(c, kind))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def read_table(out_dir: str | Path):
    """Return ``out_dir``'s ``results.parquet`` as a pyarrow Table."""
    import pyarrow.parquet as pq
    return pq.read_table(Path(out_dir) / PARQUET_NAME)


def write_parquet(out_dir: str | Path, columns: Sequence[str] | None = None) -> Path:
    """Rewrite ``results.parquet`` from the journal (sorted by index), atomically."""
    import pyarrow.parquet as pq
    out = Path(out_dir)
    header, rows, _ = _read_csv(out / CSV_NAME)
    columns = list(columns or header or [])
    rows.sort(key=lambda r: r['index'])
    target = out / PARQUET_NAME
    temporary = out / f'.{PARQUET_NAME}.{os.getpid()}.tmp'
    pq.write_table(to_table(rows, columns), temporary)
    os.replace(temporary, target)
    return target


class ResultsWriter:
    """
    Append result rows to ``out_dir``'s journal, chunk by chunk (module docstring).

    :param columns: the row columns, in order (``quad_bg_sim.sweep.worker.columns``).
    :param resume: continue an existing journal (its header must be ``columns``; a partial last
        line is cut off); without it an existing journal is refused.
    :param parquet_every: chunks between two Parquet rewrites (0: at the end only).
    :raises ValueError: an existing journal without ``resume``, or one with other columns.
    """

    def __init__(self, out_dir: str | Path, columns: Sequence[str], resume: bool = False,
                 parquet_every: int = PARQUET_EVERY) -> None:
        self.out = Path(out_dir)
        self.columns = list(columns)
        self.path = self.out / CSV_NAME
        self.parquet_every = parquet_every
        self._chunks = 0
        self.rows_written = 0
        header, rows, end = _read_csv(self.path)
        exists = self.path.exists() and self.path.stat().st_size > 0
        if rows and not resume:
            raise ValueError(f'{self.out} already holds results ({CSV_NAME}): --resume to '
                             'continue them, or another --out')
        if resume and header is not None and header != self.columns:
            raise ValueError(f"{self.path}: its columns are not the study's (another study?):"
                             ' --out another folder')
        self.out.mkdir(parents=True, exist_ok=True)
        self.done = {int(r['index']) for r in rows}
        self._stream = open(self.path, 'r+b' if exists else 'wb')
        if exists and header is not None and resume:
            self._stream.truncate(end)
            self._stream.seek(end)
        else:
            self._stream.truncate(0)
            self._write_lines([self.columns])

    def _write_lines(self, lines: Iterable[Sequence[Any]]) -> None:
        buffer = io.StringIO(newline='')
        writer = csv.writer(buffer, lineterminator='\n')
        for line in lines:
            writer.writerow(line)
        self._stream.write(buffer.getvalue().encode())
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def write(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Append a chunk's rows (one write, flushed and fsynced)."""
        rows = list(rows)
        self._write_lines([[_cell(r.get(c)) for c in self.columns] for r in rows])
        self.done.update(int(r['index']) for r in rows)
        self.rows_written += len(rows)
        self._chunks += 1
        if self.parquet_every and self._chunks % self.parquet_every == 0:
            write_parquet(self.out, self.columns)

    def close(self) -> Path:
        """Close the journal and write the final Parquet file; return its path."""
        if not self._stream.closed:
            self._stream.close()
        return write_parquet(self.out, self.columns)

    def __enter__(self) -> 'ResultsWriter':
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._stream.closed:
            self._stream.close()


def is_number(value: Any) -> bool:
    """Return whether ``value`` is a finite float (not None, not NaN)."""
    return isinstance(value, (int, float)) and math.isfinite(value)
