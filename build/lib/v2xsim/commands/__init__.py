"""The `v2xsim` subcommands: each module has `add_arguments(parser)` and `run(args) -> int`."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from v2xsim.constants import DEFAULT_VERSION
from v2xsim.errors import UserError

#: what reading a damaged table raises (a record without a key, a token no record has, a
#: value of the wrong kind): the reader trusts the tables, `validate` is what checks them
DAMAGE_ERRORS: tuple[type[Exception], ...] = (KeyError, IndexError, TypeError, AttributeError)


@contextlib.contextmanager
def damage_as_user_error(dataroot: Path, version: str) -> Iterator[None]:
    """A command reading the dataset at `dataroot` prints damage as one line that points to
    `v2xsim validate` (which names every problem), not as a traceback."""
    try:
        yield
    except DAMAGE_ERRORS as exc:
        # KeyError's str() is the repr of its message: a sentence reads better without quotes
        said = exc.args[0] if isinstance(exc, KeyError) and exc.args else None
        detail = said if isinstance(said, str) and " " in said else str(exc)
        validate = f"v2xsim validate {dataroot}"
        if version != DEFAULT_VERSION:
            validate += f" --version {version}"
        raise UserError(
            f"dataset at {dataroot} is damaged ({type(exc).__name__}: {detail}); run "
            f"`{validate}` to list its problems"
        ) from exc
