"""Argument parsing the timing scripts share, so that a bad value is one line naming it and what
is allowed (as in `v2xsim`), not a traceback or a figure of "nan" or "inf".

    parser = script_parser(__doc__)
    parser.add_argument("--repeat", type=at_least(1), default=3)

Importing it unsets an empty OMP_NUM_THREADS, as `v2xsim` does, so it comes before torch: every
script imports it (or `trained_networks`, which does) ahead of anything that loads torch.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from v2xsim.cli import OneLineErrorParser, drop_empty_thread_count

drop_empty_thread_count()  # before any script's torch: libgomp's warning broke one-line errors


def script_parser(doc: str | None) -> argparse.ArgumentParser:
    """A parser whose errors are one line; its description is the docstring's first paragraph."""
    return OneLineErrorParser(description=(doc or "").split("\n\n")[0])


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse `type`: a whole number >= `minimum`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value}; allowed: a whole number >= {minimum}")
        return value

    parse.__name__ = f"whole number >= {minimum}"
    return parse


def non_negative_metres(text: str) -> float:
    """An argparse `type`: a finite distance >= 0 (nan made every car 'others only')."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value >= 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"{text}; allowed: a finite number of metres >= 0")
    return value


non_negative_metres.__name__ = "metres >= 0"
