"""Output sets of the ``detect`` commands: checked before any work, written whole or not at all.

:func:`vinescout.io.write_output_set` writes every file of a set under a temporary name
before renaming any into place. :func:`check_targets` refuses a set whose names are
taken by folders (or, for a folder, by a file) before the work starts, so a command that
cannot write its results says so at once instead of after minutes of work;
:func:`write_set` checks again and writes the set. A set that holds a folder of many
files (``detect synth``'s ``images/``) is staged whole beside its destination and
swapped in (:func:`write_folder_set`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

from vinescout.io import OutputFolderError, Writer, current_umask, staging_file, write_output_set


def check_targets(out: str | os.PathLike, files: Iterable[str] = (), folders: Iterable[str] = ()) -> None:
    """Refuse a set whose file names are folders in ``out`` (or whose folder names are files)."""
    out = Path(out)
    for name in files:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            raise OutputFolderError(f"{p}: is a folder, but the results need this name for a file "
                                    "(move or remove the folder)")
    for name in folders:
        p = out / name
        if os.path.lexists(p) and not p.is_dir():
            raise OutputFolderError(f"{p}: is a file, but the results need this name for a folder "
                                    "(move or remove the file)")


def write_set(out: str | os.PathLike, writers: Mapping[str, Writer], *, optional: Iterable[str] = ()) -> list[Path]:
    """:func:`vinescout.io.write_output_set` after :func:`check_targets`: all files or none;
    a member of ``optional`` not written this time is removed with the same commit."""
    check_targets(out, writers)
    return write_output_set(out, dict(writers), optional=optional)


def move_writer(src: str | os.PathLike) -> Writer:
    """A writer that moves an already written file (same file system) or copies it."""
    return lambda p: shutil.move(os.fspath(src), os.fspath(p))


def write_folder_set(out: str | os.PathLike, folder: str,
                     fill: Callable[[Path], Mapping[str, Writer]]) -> Path:
    """Write ``out/folder`` (many files) and a few files beside it as one set; returns the folder.

    ``fill(stage)`` writes the folder's files into a staging folder ``out/.<folder>.*.tmp``
    and returns the writers of the files beside it, which are then written under temporary
    names. Only when all of that succeeded is the previous ``out/folder`` moved aside, the
    staged one renamed into its place and the files renamed over theirs; a failure at any
    step (an interrupt included) puts the previous folder back and removes what was staged,
    and the previous folder is deleted once the new set is in place. So the folder is
    replaced whole, never merged: files in the old one are gone with it. Staging folders a
    killed run left behind are removed on the next run (a run killed between the two
    renames leaves the previous folder as ``out/.<folder>.*.old``).
    """
    out = Path(out)
    target = out / folder
    check_targets(out, folders=[folder])
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob(f".{folder}.*.tmp"):
        if stale.is_dir() and not stale.is_symlink():
            shutil.rmtree(stale, ignore_errors=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{folder}.", suffix=".tmp", dir=out))
    os.chmod(stage, 0o777 & ~current_umask())  # mkdtemp makes 0700; results should be readable
    staged: list[tuple[Path, Path]] = []
    aside: Path | None = None
    swapped = False
    try:
        writers = fill(stage)
        check_targets(out, files=writers, folders=[folder])
        for name, write in writers.items():
            tmp = staging_file(out, name)
            staged.append((tmp, out / name))
            write(tmp)
        if os.path.lexists(target):
            aside = Path(tempfile.mkdtemp(prefix=f".{folder}.", suffix=".old", dir=out))
            os.rmdir(aside)
            os.rename(target, aside)
        os.rename(stage, target)
        swapped = True
        for tmp, final in staged:
            os.replace(tmp, final)
    except BaseException:
        if swapped:
            with contextlib.suppress(OSError):
                os.rename(target, stage)
        if aside is not None:
            with contextlib.suppress(OSError):
                os.rename(aside, target)
        shutil.rmtree(stage, ignore_errors=True)
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    return target
