"""One error base class for the whole package."""

from __future__ import annotations


class VinescoutError(ValueError):
    """The project's "bad input" error; the CLI maps it to exit code 2."""
