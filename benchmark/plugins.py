"""`v2xsim bench --plugin MODULE`: import a module of the user's before the benchmark starts, so
that the methods it registers (`models.registry.register_method`) can be benched like ours.

A spawned training worker (`benchmark.scheduler`) starts with our registry alone, so it imports
the same plugins first: `loaded_plugins()` is what it is handed.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Sequence
from pathlib import Path

#: plugin reference as given -> the methods it registered (each is imported once per process)
_LOADED: dict[str, list[str]] = {}
#: plugin reference -> the SHA-256 of its source file (what results.json records of it)
_SOURCES: dict[str, str] = {}


def add_plugin_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """`--plugin MODULE` (repeatable) into `args.plugins`; `what` ends its help."""
    parser.add_argument(
        "--plugin",
        dest="plugins",
        action="append",
        default=[],
        metavar="MODULE",
        help="import this Python module (dotted name, or a .py file) first: it may register "
        f"methods of its own with models.registry.register_method; {what}",
    )


def load_plugins(refs: Sequence[str]) -> list[str]:
    """Import each plugin (a dotted module name, or the path of a .py file) once; the names of
    the methods they registered. ValueError with one line naming the plugin that fails."""
    from models.registry import METHODS

    names: list[str] = []
    for ref in dict.fromkeys(refs):  # a plugin given twice is loaded (and named) once
        if ref not in _LOADED:
            before = set(METHODS)
            module = _import(ref)
            _LOADED[ref] = [name for name in METHODS if name not in before]
            source = getattr(module, "__file__", None)
            if source and Path(source).is_file():
                _SOURCES[ref] = hashlib.sha256(Path(source).read_bytes()).hexdigest()
        names += _LOADED[ref]
    return names


def loaded_plugins() -> tuple[str, ...]:
    """The plugins this process has loaded, in order."""
    return tuple(_LOADED)


def plugin_sources(refs: Sequence[str]) -> dict[str, str]:
    """{plugin: SHA-256 of its source file} of the loaded `refs`: a results file says which code
    of a plugin it scored (git's `source_revision` does not see a file outside the checkout)."""
    return {ref: _SOURCES[ref] for ref in dict.fromkeys(refs) if ref in _SOURCES}


def _import(ref: str):
    path = Path(ref)
    try:
        if ref.endswith(".py"):
            if not path.is_file():
                raise ValueError(f"--plugin {ref}: no such file")
            # as `python plugin.py` would: its folder on the path, so it imports its siblings
            folder = str(path.resolve().parent)
            if folder not in sys.path:
                sys.path.insert(0, folder)
            name = f"v2xsim_plugin_{path.stem}_{len(_LOADED)}"
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
            return module
        # as `python -m` would: a dotted name is looked up from the working folder too (the
        # `v2xsim` script's own folder is what sys.path starts with, not the working one)
        added = os.getcwd() not in sys.path
        if added:
            sys.path.insert(0, os.getcwd())
        try:
            return importlib.import_module(ref)
        finally:
            if added:
                sys.path.remove(os.getcwd())
    except ValueError as exc:
        message = str(exc)
        raise ValueError(
            message if message.startswith("--plugin") else f"--plugin {ref}: {message}"
        ) from None
    except Exception as exc:  # the plugin's own error: named, in one line
        raise ValueError(f"--plugin {ref}: {type(exc).__name__}: {exc}") from None
