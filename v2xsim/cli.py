"""The `v2xsim` command line: thin subcommands over library functions.

Each subcommand module exposes `add_arguments(parser)` and `run(args) -> int`; `UserError`
(and `ValueError` raised for bad values by library code) print as one line and exit 2, as do
argparse's own errors (`OneLineErrorParser`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from v2xsim.errors import UserError

#: subcommand -> (module with add_arguments/run, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "generate": ("v2xsim.commands.generate", "simulate a town and write a nuScenes-format dataset"),
    "validate": ("v2xsim.commands.validate", "check a dataset's tables, tokens and files"),
    "info": ("v2xsim.commands.info", "summarise a dataset (scenes, frames, agents, size)"),
    "render": (
        "v2xsim.commands.render",
        "bird's-eye picture of a sample: every agent's points + boxes",
    ),
    "bench": ("benchmark.command", "train and score DiscoNet and the baselines (paper Tables 1-3)"),
    "seeds": (
        "benchmark.seeds_command",
        "mean, spread and the paper's ordering over several seeds' bench results",
    ),
}


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse whose errors (a bad type, a bad choice, flags that exclude each other) are one
    line, as the commands' own errors, not the whole usage block (17 lines for generate) first;
    `--help` is argparse's own."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def version_line() -> str:
    """`v2xsim --version`: the package version, and the commit when run from a checkout."""
    from v2xsim.provenance import package_version, source_revision

    revision = source_revision()
    return f"v2xsim {package_version()}" + (f" (commit {revision})" if revision else "")


class _VersionAction(argparse.Action):
    """`--version`, asking git only when it is given (not on every command)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs) -> None:
        kwargs.setdefault("help", "print the version (and commit) and exit")
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> NoReturn:
        print(version_line())  # on stdout, as argparse's own version action
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(prog="v2xsim", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineErrorParser)
    sub.required = True
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_run=module.run, _parser=p)
    return parser


def drop_empty_thread_count(environ: dict[str, str] = os.environ) -> None:
    """Unset an empty OMP_NUM_THREADS (`OMP_NUM_THREADS= v2xsim ...`, a script exporting an
    unset variable) before torch loads: libgomp ignores the empty value, as it would an unset
    one, but first prints "libgomp: Invalid value ..." ahead of every command's output, so a
    one-line error became two lines. Runs before any subcommand imports torch."""
    if "OMP_NUM_THREADS" in environ and not environ["OMP_NUM_THREADS"].strip():
        del environ["OMP_NUM_THREADS"]


def main(argv: Sequence[str] | None = None) -> int:
    drop_empty_thread_count()
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # as parse_args, but named by the subcommand that was given them
        args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return int(args._run(args) or 0)
    except (UserError, ValueError) as exc:
        print(f"v2xsim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # on a terminal a progress bar may hold the line: start a new one
        start = "\n" if sys.stderr.isatty() else ""
        print(f"{start}v2xsim {args.command}: interrupted (resume with --resume)", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # `v2xsim info | head`: the reader left, which is no error; Python would print one
        # when it flushes stdout at exit, so stdout goes to devnull first
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
