"""The append-only results file every sweep writes: one CSV line per finished unit of
work (an episode, a seed of a study), flushed and fsynced as it ends, so that a killed
sweep loses only what was running and the next run resumes from the file.

A file is refused, naming it and the line, when its header is not the sweep's own or a
row is malformed; a line cut short by a kill is dropped (and redone).
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from vinescout.errors import VinescoutError

Key = Callable[[dict], tuple]


class SweepError(VinescoutError):
    """A sweep that cannot run as asked (bad option, foreign results file, ...)."""


def format_value(v) -> str:
    """A results cell: booleans as true/false, floats rounded to 6 digits, never NaN or inf."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if not math.isfinite(v):
            raise VinescoutError(f"non-finite value {v} in a results row")
        return repr(round(v, 6))
    return str(v)


def read_rows(path: Path, columns: Sequence[str], key: Key, kind: str) -> tuple[list[dict], int]:
    """Rows of a ``kind`` results file and the number of incomplete trailing lines dropped.

    Refuses, naming the file and line, anything that is not such a file: another header,
    a row with the wrong number of fields, or one whose ``key`` cannot be read.
    """
    if not path.exists():
        return [], 0
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"{path}: cannot read the results file ({exc})") from None
    dropped = 0
    if text and not text.endswith("\n"):  # a write cut short by a kill: that unit is redone
        text = text[: text.rfind("\n") + 1]
        dropped = 1
    if not text.strip():
        return [], dropped
    reader = csv.DictReader(io.StringIO(text))
    if tuple(reader.fieldnames or ()) != tuple(columns):
        raise SweepError(f"{path}: not a vinescout {kind} results file (header {reader.fieldnames!r} "
                         f"differs from the expected {list(columns)}); choose another --out or move it away")
    rows = []
    for i, r in enumerate(reader, start=2):
        if None in r or any(v is None for v in r.values()):
            raise SweepError(f"{path}:{i}: malformed row (wrong number of fields)")
        try:
            key(r)
        except (TypeError, ValueError, KeyError):
            raise SweepError(f"{path}:{i}: malformed row (its key fields are not numbers)") from None
        rows.append(r)
    return rows, dropped


class ResultsFile:
    """Append-only CSV with header ``columns``, one flushed and fsynced line per row."""

    def __init__(self, path: Path, columns: Sequence[str], key: Key, kind: str) -> None:
        self.path = path
        self.columns = tuple(columns)
        rows, dropped = read_rows(path, self.columns, key, kind)
        self.dropped = dropped
        if dropped:  # cut the partial line so that appends start on a fresh one
            keep = path.read_bytes()
            path.write_bytes(keep[: keep.rfind(b"\n") + 1])
        self.rows = rows
        new = not path.exists() or path.stat().st_size == 0
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = path.open("a", encoding="utf-8", newline="")
        self._w = csv.writer(self._f, lineterminator="\n")
        if new:
            self._w.writerow(self.columns)
            self._sync()

    def _sync(self) -> None:
        self._f.flush()
        os.fsync(self._f.fileno())

    def append(self, row: dict) -> None:
        cells = [format_value(row.get(k, "")) for k in self.columns]
        line = io.StringIO()
        csv.writer(line, lineterminator="\n").writerow(cells)
        self._f.write(line.getvalue())  # one write: a kill leaves at most one partial line
        self._sync()
        self.rows.append(dict(zip(self.columns, cells)))

    def close(self) -> None:
        self._f.close()


def latest_rows(rows: Iterable[dict], key: Key) -> dict[tuple, dict]:
    """The last row per key (a retried unit replaces its failed try)."""
    out: dict[tuple, dict] = {}
    for r in rows:
        out[key(r)] = r
    return out
