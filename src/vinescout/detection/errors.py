"""The detection package's error types: each is a :class:`~vinescout.errors.VinescoutError`
(a ``ValueError``), so callers catch one base and the CLI maps every one to a single line and
exit code 2. Messages name the file and the field at fault and say what was expected."""

from __future__ import annotations

from typing import Sequence

from vinescout.errors import VinescoutError


class ModelError(VinescoutError):
    """A model file (ONNX or torch checkpoint) that is missing, unreadable, unsafe or not one of ours."""


class ImageError(VinescoutError):
    """An image file that cannot be read, or one past the documented size limit."""


class OptionError(VinescoutError):
    """An option or setting outside its valid range (NaN, infinity, zero epochs, an unknown split)."""


class DatasetError(VinescoutError):
    """A dataset that is unreadable, empty, or holds invalid annotations (without ``skip_invalid``).

    ``issues`` keeps every problem found; the message itself is one line.
    """

    def __init__(self, message: str, issues: Sequence[object] = ()) -> None:
        self.issues = list(issues)
        super().__init__(message)


class DatasetWarning(UserWarning):
    """Annotations or images were skipped (``skip_invalid=True``); the message counts them per reason."""
