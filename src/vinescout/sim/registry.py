"""Name -> class registries for the closed loop's extension points (planners, backends).

A built-in class registers itself when its module is imported; the registry imports the
built-in modules the first time a name is looked up, so ``vinescout --help`` stays fast
and a user's class registered anywhere before the lookup is found the same way.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Callable, TypeVar

from vinescout.errors import VinescoutError

T = TypeVar("T")


class Registry(dict):
    """A dict of name -> factory with a class decorator and clear lookup errors."""

    def __init__(self, kind: str, builtin_modules: tuple[str, ...]) -> None:
        super().__init__()
        self.kind = kind
        self._builtin = builtin_modules
        self._loaded = False

    def register(self, name: str) -> Callable[[T], T]:
        """Class decorator: make ``cls`` available by ``name`` (re-registering the same
        class, e.g. a module run twice in a notebook, replaces it)."""

        def deco(cls: T) -> T:
            old = dict.get(self, name)
            if old is not None and old is not cls and \
                    (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
                raise VinescoutError(f"{self.kind} name {name!r} is already registered by {old!r}")
            self[name] = cls
            return cls

        return deco

    def _load(self) -> None:
        if not self._loaded:
            for mod in self._builtin:
                importlib.import_module(mod)
            self._loaded = True

    def names(self) -> list[str]:
        self._load()
        return list(self)

    def make(self, name: str, **options):
        """A fresh instance by registered name (options go to its constructor)."""
        self._load()
        if name not in self:
            raise VinescoutError(f"unknown {self.kind} {name!r}; known: {', '.join(self)}")
        cls = self[name]
        accepted = _keywords(cls)
        unknown = sorted(set(options) - accepted) if accepted is not None else []
        if unknown:
            raise VinescoutError(f"{self.kind} {name!r}: unknown option(s) {', '.join(unknown)}; it takes: "
                                 f"{', '.join(sorted(accepted)) or 'none'}")
        try:
            return cls(**options)
        except TypeError as exc:
            raise VinescoutError(f"{self.kind} {name!r}: bad options {sorted(options)} ({exc})") from None


def _keywords(cls) -> set[str] | None:
    """The keyword options ``cls(...)`` takes, following ``**kwargs`` up the base classes'
    constructors; None when that cannot be told (a factory, a ``**kwargs`` at the root)."""
    names: set[str] = set()
    for klass in getattr(cls, "__mro__", ()):
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        try:
            params = inspect.signature(init).parameters.values()
        except (TypeError, ValueError):
            return None
        names |= {p.name for p in params if p.name != "self"
                  and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            return names
    return None
