"""The `skingim` command line.

Each subcommand lives in `skingim/commands/<name>.py` and defines `register(subparsers)`, which adds
its parser and sets `func` (args -> dict of results). Commands that report numbers accept `--json`:
one JSON object on one line on stdout; otherwise a short human summary. User errors
(`SkingimError`) print one line on stderr and exit with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from skingim.errors import SkingimError

COMMANDS = ["info", "gim", "decompose", "encode", "decode", "eval", "view", "batch", "export"]


class Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr and exit 2, like every other user error
    (the usage is in --help; the subcommand parsers are of this class too)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="skingim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"skingim.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"skingim.commands.{name}":
                continue  # command not built yet
            raise
        mod.register(sub)
    return parser


def emit(result: dict, as_json: bool) -> None:
    """Print a command's result: one JSON line, or `key: value` lines."""
    if as_json:
        print(json.dumps(result, separators=(",", ":"), default=_jsonable))
        return
    for key, value in result.items():
        if isinstance(value, (list, dict)) and len(str(value)) > 200:
            continue
        if isinstance(value, float):
            value = f"{value:.6g}"
        print(f"{key}: {value}")


def _jsonable(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = args.func(args)
    except SkingimError as exc:
        print(f"skingim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("skingim: interrupted", file=sys.stderr)
        return 130
    if isinstance(result, dict):
        emit(result, getattr(args, "json", False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
