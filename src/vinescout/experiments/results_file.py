"""The append-only results file every sweep writes: one CSV line per finished unit of
work (an episode, a seed of a study), flushed and fsynced as it ends, so that a killed
sweep loses only what was running and the next run resumes from the file.

A file is refused, naming it and the line, when its header is not the sweep's own, a
row is malformed or holds values the sweep cannot have written (a hand edit: 999 of 8
waypoints reached), or a finished unit appears twice (only a failed try, a row with an
``error``, may be followed by its retry); a line cut short by a kill is dropped (and
redone).
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from vinescout.errors import VinescoutError

Key = Callable[[dict], tuple]
Check = Callable[[dict], "str | None"]
"""A row's values checked: what is wrong with them, or None."""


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


def read_rows(path: Path, columns: Sequence[str], key: Key, kind: str,
              check: Check | None = None) -> tuple[list[dict], int]:
    """Rows of a ``kind`` results file and the number of incomplete trailing lines dropped.

    Refuses, naming the file and line, anything that is not such a file: another header,
    a row with the wrong number of fields, one whose ``key`` cannot be read, one whose
    values ``check`` finds wrong, or a second finished row of the same key.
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
    finished: dict[tuple, int] = {}  # key -> line of its row without an error
    for i, r in enumerate(reader, start=2):
        if None in r or any(v is None for v in r.values()):
            raise SweepError(f"{path}:{i}: malformed row (wrong number of fields)")
        try:
            k = key(r)
        except (TypeError, ValueError, KeyError):
            raise SweepError(f"{path}:{i}: malformed row (its key fields are not numbers)") from None
        problem = check(r) if check is not None else None
        if problem:
            raise SweepError(f"{path}:{i}: {problem}; this file was not written by this sweep as it stands "
                             "(fix or delete the line, or choose another --out)")
        if k in finished:
            raise SweepError(f"{path}:{i}: repeats the finished row on line {finished[k]} ({k}); a row may only "
                             "follow a failed try of its own (delete one of the two)")
        if not r.get("error"):
            finished[k] = i
        rows.append(r)
    return rows, dropped


class ResultsFile:
    """Append-only CSV with header ``columns``, one flushed and fsynced line per row."""

    def __init__(self, path: Path, columns: Sequence[str], key: Key, kind: str, check: Check | None = None) -> None:
        self.path = path
        self.columns = tuple(columns)
        rows, dropped = read_rows(path, self.columns, key, kind, check)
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


def check_out_folder(out: Path) -> Path:
    """``out`` as a Path, refused when it exists and is not a folder."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a folder")
    return out


@contextmanager
def sweep_session(path: Path, columns: Sequence[str], key: Key, kind: str, check: Check | None, *,
                  work: bool, scheduler: str | None, workers: int | None) -> Iterator[tuple]:
    """(results file, executor or None) for one run of a sweep; both closed at the end.

    The executor is reached first, and only when there is ``work``: an unreachable
    scheduler is a ``SweepError`` before the results file is opened (and so created),
    which leaves ``out`` as it was. The executor is ``vinescout.parallel.executor``'s
    (submit, as_completed, close); its close is this session's.
    """
    from vinescout.parallel import ExecutorError, executor

    pool = None
    if work:
        try:
            pool = executor(scheduler, workers)
        except ExecutorError as exc:
            raise SweepError(str(exc)) from None
    try:
        results = ResultsFile(path, columns, key, kind, check)
    except BaseException:
        if pool is not None:
            pool[2]()
        raise
    try:
        yield results, pool
    finally:
        try:
            if pool is not None:
                pool[2]()
        finally:
            results.close()


def latest_rows(rows: Iterable[dict], key: Key) -> dict[tuple, dict]:
    """The last row per key (a retried unit replaces its failed try)."""
    out: dict[tuple, dict] = {}
    for r in rows:
        out[key(r)] = r
    return out


def number_problems(row: dict, *, counts: Iterable[str] = (), amounts: Iterable[str] = (),
                    flags: Iterable[str] = ()) -> list[str]:
    """What is wrong with a row's numbers: ``counts`` must be whole numbers >= 0,
    ``amounts`` finite numbers >= 0, ``flags`` true or false (an empty cell is wrong)."""
    out = []
    for name in counts:
        try:
            ok = int(row[name]) >= 0
        except ValueError:
            ok = False
        if not ok:
            out.append(f"{name} must be a whole number >= 0, got {row[name]!r}")
    for name in amounts:
        try:
            v = float(row[name])
            ok = math.isfinite(v) and v >= 0
        except ValueError:
            ok = False
        if not ok:
            out.append(f"{name} must be a finite number >= 0, got {row[name]!r}")
    for name in flags:
        if row[name] not in ("true", "false"):
            out.append(f"{name} must be true or false, got {row[name]!r}")
    return out
