"""File output: a result file is either the old one or the complete new one, and a
command's set of files appears whole or not at all. Also the checks of command-line
input that guard the output: an ``--out`` folder that can hold it, numbers JSON can hold;
and the one way input files of JSON and TOML are read (``read_json``, ``read_toml``):
with a size limit, strict numbers, and every failure one error naming the file."""

from __future__ import annotations

import contextlib
import errno
import glob
import json
import math
import os
import signal
import tempfile
import threading
import tomllib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Callable

from vinescout.errors import VinescoutError

Writer = Callable[[Path], None]
"""Writes one output file to the path it is given (a temporary name in the folder)."""


class OutputFolderError(VinescoutError):
    """An output folder that cannot hold the results (a file, not writable, under a file)."""


class OutputWriteError(OSError):
    """Writing an output set failed; the message names the file and the reason."""


def atomic_write(path: str | os.PathLike, write: Writer) -> Path:
    """Call ``write(tmp_path)`` then move the file into place atomically.

    The temporary file lives in the destination folder (same file system), so the final
    ``os.replace`` is atomic; it is removed if ``write`` fails.
    """
    path = Path(path)
    if path.is_dir():  # os.replace would say so naming the staging file
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = staging_file(path.parent, path.name)
    try:
        write(tmp_path)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def current_umask() -> int:
    """The process's umask (read by setting and restoring it): the permissions a staged
    result gets, as if it had been created in place."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return atomic_write(path, lambda p: p.write_bytes(data))


def json_text(obj: Any, indent: int | None = 2) -> str:
    """JSON as RFC 8259 has it: NaN or infinity anywhere is an error, not a bare `NaN`."""
    return json.dumps(obj, indent=indent, sort_keys=False, default=_json_default, allow_nan=False) + "\n"


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    return atomic_write_text(path, json_text(obj))


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


# --- writers for an output set: the content is made before any file is touched ---------


def text_writer(text: str) -> Writer:
    return lambda p: p.write_text(text, encoding="utf-8")


def json_writer(obj: Any, indent: int | None = 2) -> Writer:
    """Serialize now, so that a value JSON cannot hold fails before the set is staged."""
    return text_writer(json_text(obj, indent))


def figure_writer(fig: Any, dpi: int = 120) -> Writer:
    """A matplotlib figure as PNG."""
    return lambda p: fig.savefig(p, format="png", dpi=dpi, bbox_inches="tight")


def write_output_set(out_dir: str | os.PathLike, writers: dict[str, Writer], *,
                     optional: Iterable[str] = ()) -> list[Path]:
    """Write a command's whole set of output files into ``out_dir``, or none of them.

    Each ``writers[name](tmp_path)`` writes one file under a temporary name in the
    folder; only when all succeeded are they renamed into place (SIGINT and SIGTERM wait
    until those few renames are done), so a failure or an interrupt while writing leaves
    the previous set as it was and no stray temporary files. The renames are one step
    too: a place that cannot take its file (a folder of that name) is refused before
    any file is touched, and if a rename fails, those done are undone and the files
    they replaced put back.

    ``optional`` names the members of the set a run may leave out (a flight's animation):
    one not in ``writers`` this time is removed in the same step, so that the folder
    never shows an earlier run's member beside the new set.

    Temporary files that an earlier killed run left for the same names are removed;
    other files in the folder are left alone. A failure to write is an
    ``OutputWriteError`` naming the file.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"output folder {out} exists and is not a folder")
    _guarded(out, out.mkdir, parents=True, exist_ok=True)
    dropped = [out / name for name in dict.fromkeys(optional) if name not in writers]
    for name in writers:
        _check_place(out / name)
    staged: list[tuple[Path, Path]] = []
    try:
        for name, write in writers.items():
            _remove_stale(out, name)
            tmp_path = _guarded(out / name, staging_file, out, name)
            staged.append((tmp_path, out / name))
            _guarded(out / name, write, tmp_path)
        for final in dropped:
            _remove_stale(out, final.name)
        with _signals_held():
            _commit(staged, dropped)
    except BaseException:
        for tmp_path, _ in staged:
            tmp_path.unlink(missing_ok=True)
        raise
    return [final for _, final in staged]


def _check_place(target: Path) -> None:
    """A member's place holds a file or nothing: a folder there is refused before any
    file of the set is touched (``os.replace`` cannot put a file over it)."""
    if target.is_dir() and not target.is_symlink():
        err = OutputWriteError(f"cannot write {target}: {os.strerror(errno.EISDIR)}")
        err.errno = errno.EISDIR
        raise err


def _commit(staged: list[tuple[Path, Path]], dropped: list[Path]) -> None:
    """Rename the staged files into place and move the dropped members away, all or none.

    Each file replaced or dropped is first kept aside under a temporary name (a second
    link to it, else the file renamed); when a step fails, the steps done are undone in
    reverse order and the files kept aside put back. On success they are removed.
    """
    for _, final in staged:  # again: a folder may have appeared while the files were written
        _check_place(final)
    done: list[tuple[Path, Path | None]] = []  # (place, the previous file kept aside or None)
    try:
        for tmp_path, final in staged:
            kept = _keep_aside(final, move=False)
            done.append((final, kept))
            _guarded(final, os.replace, tmp_path, final)
        for final in dropped:
            if os.path.lexists(final) and not (final.is_dir() and not final.is_symlink()):
                done.append((final, _keep_aside(final, move=True)))
    except BaseException:
        for final, kept in reversed(done):
            with contextlib.suppress(OSError):
                if kept is None:
                    if not final.is_dir() or final.is_symlink():
                        final.unlink(missing_ok=True)
                else:
                    os.replace(kept, final)
                    kept.unlink(missing_ok=True)  # left where both were links to one file (rename does nothing)
        raise
    for _, kept in done:
        if kept is not None:
            with contextlib.suppress(OSError):
                os.unlink(kept)


def _keep_aside(final: Path, *, move: bool) -> Path | None:
    """The file now at ``final`` under a temporary name beside it (None if there is none):
    a second link, so that ``final`` stays in place until it is replaced, or with
    ``move`` (or where links cannot be made) the file itself renamed."""
    if not os.path.lexists(final):
        return None
    aside = final.with_name(f".{final.name}.{os.urandom(6).hex()}.prev.tmp")
    if not move:
        try:
            os.link(final, aside, follow_symlinks=False)
            return aside
        except (OSError, NotImplementedError):  # a file system without links: rename instead
            pass
    _guarded(final, os.replace, final, aside)
    return aside


def _guarded(target: Path, step: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """Run one file-system step; an ``OSError`` becomes one that names ``target``."""
    try:
        return step(*args, **kwargs)
    except OutputWriteError:
        raise
    except OSError as exc:
        err = OutputWriteError(f"cannot write {target}: {_reason(exc)}")
        err.errno = exc.errno
        raise err from exc


def staging_file(folder: str | os.PathLike, name: str) -> Path:
    """A new empty temporary file for ``name`` in ``folder`` (``.name.*.tmp``, readable as a
    result created in place would be: mkstemp makes 0600)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~current_umask())
    return Path(tmp)


def _remove_stale(out: Path, name: str) -> None:
    """Staging files of ``name`` left by a run that was killed (SIGKILL cannot clean up)."""
    for stale in glob.glob(os.path.join(glob.escape(str(out)), f".{glob.escape(name)}.*.tmp")):
        with contextlib.suppress(OSError):
            os.unlink(stale)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT/SIGTERM arriving now are acted on when the block ends. Python handlers run
    in the main thread whichever thread received the signal, so a signal mask would not
    do (numpy's BLAS threads would take the signal); elsewhere nothing is held."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        for signum in caught:
            _deliver(signum, previous[signum])


def _deliver(signum: int, handler: Any) -> None:
    if callable(handler):
        handler(signum, None)
    elif handler != signal.SIG_IGN:  # the default action (or a handler not set from Python)
        signal.raise_signal(signum)


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


# --- checks of command-line input, before any work --------------------------------------


def check_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Refuse an output folder that cannot hold the results, before any work is done.

    The folder may exist (its other files are left alone) or be created; it must not be
    a file (``/dev/null`` included), lie under a file, or sit where files cannot be made.
    """
    out = Path(path)
    try:
        if out.exists() and not out.is_dir():
            raise OutputFolderError(f"{option} {out}: exists and is not a folder; give a folder "
                                    "(it is created if missing)")
        base = _nearest_existing(out)
        if not base.is_dir():
            raise OutputFolderError(f"{option} {out}: {base} is a file, not a folder")
    except OSError as exc:
        raise OutputFolderError(f"{option} {out}: cannot check the folder: {_reason(exc)}") from None
    _probe_writable(base, out, option)
    return out


def _nearest_existing(path: Path) -> Path:
    for p in (path, *path.parents):
        if os.path.lexists(p):
            return p
    return Path(".")


def _probe_writable(folder: Path, out: Path, option: str) -> None:
    """Make and remove a file: the one test that also holds for root, /proc and read-only mounts."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".vinescout-probe.", suffix=".tmp", dir=folder)
    except OSError as exc:
        where = "" if folder == out else f" (in {folder})"
        raise OutputFolderError(f"{option} {out}: cannot create files there{where}: {_reason(exc)}") from None
    os.close(fd)
    os.unlink(tmp)


def out_dir_option(ctx: Any, param: Any, value: Any) -> Any:
    """Typer/click option callback: ``check_output_dir`` under the option's own name."""
    return None if value is None else check_output_dir(value, _option_name(param))


def finite_option(ctx: Any, param: Any, value: Any) -> Any:
    """Typer/click option callback: refuse NaN and infinities (JSON cannot hold them)."""
    values = value if isinstance(value, (list, tuple)) else (value,)
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            raise VinescoutError(f"{_option_name(param)} must be a finite number, got {v}")
    return value


def _option_name(param: Any) -> str:
    opts = getattr(param, "opts", None) or [f"--{getattr(param, 'name', 'value')}"]
    return max(opts, key=len)


# --- reading input files: JSON and TOML, bounded ------------------------------------------

MAX_INPUT_BYTES = 64 * 2**20
"""Largest JSON or TOML input file read where the reader sets no limit of its own (64 MiB).
Raise ``vinescout.io.MAX_INPUT_BYTES`` to read larger ones."""

InputError = Callable[[str], Exception]
"""What a reader raises: an error class of the caller's (a ``VinescoutError``) taking the message."""


def read_input_text(path: str | os.PathLike, *, error: InputError = VinescoutError, max_bytes: int | None = None,
                    limit_name: str = "vinescout.io.MAX_INPUT_BYTES") -> str:
    """The UTF-8 text of an input file, or ``error`` naming the file and why not.

    At most ``max_bytes`` (default ``MAX_INPUT_BYTES``) are read: a device or a pipe has
    no size to check first, so the read itself is bounded. ``limit_name`` is the setting
    the message tells the user to raise.
    """
    limit = MAX_INPUT_BYTES if max_bytes is None else max_bytes
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as e:
        raise error(f"{path}: cannot read the file: {_reason(e)}") from None
    if len(data) > limit:
        raise error(f"{path}: the file is larger than {limit_name.rsplit('.', 1)[-1]} ({limit:,} bytes); "
                    f"raise {limit_name} to read it")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{path}: cannot read the file: not UTF-8 text ({e.reason} at byte {e.start})") from None


def read_json(path: str | os.PathLike, *, error: InputError = VinescoutError, max_bytes: int | None = None,
              limit_name: str = "vinescout.io.MAX_INPUT_BYTES") -> Any:
    """A JSON input file parsed (``read_input_text`` for the limits), as RFC 8259 has it:
    ``NaN``, ``Infinity`` and numbers that overflow a float are refused. An empty, cut
    short, damaged or too deeply nested file is ``error`` naming the file and the place."""
    text = read_input_text(path, error=error, max_bytes=max_bytes, limit_name=limit_name)
    if not text.strip():
        raise error(f"{path}: empty file, not valid JSON (cut short while it was written?)")
    try:
        return json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)
    except json.JSONDecodeError as e:
        cut = e.msg.startswith("Unterminated") or e.pos >= len(text.rstrip()) - 1
        why = "; the file ends early: it was cut short (truncated)" if cut else ""
        raise error(f"{path}: not valid JSON ({e.msg} at line {e.lineno}, column {e.colno}){why}") from None
    except _BadNumber as e:
        raise error(f"{path}: not valid JSON: {e}") from None
    except RecursionError:
        raise error(f"{path}: not readable JSON: arrays or objects nested too deeply") from None
    except ValueError as e:  # e.g. an integer literal of more than 4300 digits
        raise error(f"{path}: not valid JSON: {e}") from None


def read_toml(path: str | os.PathLike, *, error: InputError = VinescoutError, max_bytes: int | None = None,
              limit_name: str = "vinescout.io.MAX_INPUT_BYTES") -> dict[str, Any]:
    """A TOML input file parsed (``read_input_text`` for the limits); a file that is not
    valid TOML, or nests arrays or tables too deeply, is ``error`` naming the file."""
    text = read_input_text(path, error=error, max_bytes=max_bytes, limit_name=limit_name)
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise error(f"{path}: not readable TOML: arrays or tables nested too deeply") from None
    except ValueError as e:  # TOMLDecodeError, or an integer of more than 4300 digits
        raise error(f"{path}: not valid TOML ({e})") from None


class _BadNumber(Exception):
    """Raised inside the JSON parser for a number JSON (RFC 8259) cannot hold."""


def _refuse_constant(name: str) -> Any:
    raise _BadNumber(f"{name} is not a JSON number (RFC 8259); write a finite number")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise _BadNumber(f"the number {text[:40]} overflows a 64-bit float")
    return v
