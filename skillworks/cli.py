"""The ``skillworks`` command: experiments, ablation sweeps, benchmarks and episode videos.

Each subcommand (listed once, in :mod:`skillworks.registry`) hands its arguments to the
``main(argv)`` of a module, so ``skillworks hallway --help`` is the hallway experiment's own help::

    skillworks hallway [...]          skillworks.tasks.hallway.experiment  (four-room options replication;
                                      --world continuous: skills as options on physics)
    skillworks kitchen [...]          skillworks.tasks.kitchen.experiment  (kitchen skills and options)
    skillworks option-learning [...]  skillworks.experiments.option_learning (intra-option, discovery)
    skillworks course [...]           skillworks.experiments.course   (the course reproductions)
    skillworks ablate  SUITE|FILE     skillworks.experiments.ablations (sweeps: variants × seeds, Ray)
    skillworks bench   [NAME ...]     skillworks.bench  (benchmarks/bench_*.py of a source checkout)
    skillworks render  WORLD          skillworks.render (one episode of a world as a GIF)

Every command takes ``--out`` (its run folder, default ``runs/<command>-<time>``),
``--quiet`` and ``--version``; the experiments take ``--seed`` (and ``--seeds`` where they
run several).  A bad command line is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import os
import sys
from collections.abc import Callable

from .commands import version_line
from .registry import commands

__all__ = ["main", "COMMANDS", "CommandUnavailable"]

COMMANDS: dict[str, tuple[str, str]] = commands()
"""Every subcommand → (module with ``main(argv)``, help line), from :mod:`skillworks.registry`."""


class CommandUnavailable(RuntimeError):
    """A subcommand whose module is not part of this installation."""


def _load(target: str) -> Callable[[list[str]], int | None]:
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if e.name == module_name:
            raise CommandUnavailable(f"{module_name} is not in this installation, so this command is not "
                                     "available") from None
        raise
    fn = getattr(module, attr or "main", None)
    if not callable(fn):
        raise CommandUnavailable(f"{module_name} has no {attr or 'main'}(argv) function")
    return fn


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="skillworks", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Skillworks: hierarchical RL with skills and options in 2-D physics worlds.",
        epilog="Run 'skillworks COMMAND --help' for a command's options.\n\nExamples:\n"
               "  skillworks hallway                         # the four-room replication, defaults\n"
               "  skillworks hallway --world continuous      # shipped skills as options on physics\n"
               "  skillworks ablate --list                   # built-in ablation suites\n"
               "  skillworks ablate hallway-options --seeds 10 --out runs/options\n"
               "  skillworks ablate my_sweep.toml --backend ray --ray-address auto\n"
               "  skillworks ablate my_sweep.toml --out runs/options --summarize   # a partial sweep\n"
               "  skillworks bench gridworld\n"
               "  skillworks render worlds/FourRooms-v0 --out runs/episode")
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``skillworks`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        _top_parser().print_help()
        return 0 if argv else 2
    if argv[0] == "--version":
        print(version_line())
        return 0
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        close = difflib.get_close_matches(command, list(COMMANDS), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        print(f"skillworks: error: unknown command {command!r}{hint} (commands: {', '.join(COMMANDS)})",
              file=sys.stderr)
        return 2
    try:
        fn = _load(COMMANDS[command][0])
    except CommandUnavailable as e:
        print(f"skillworks {command}: error: {e}", file=sys.stderr)
        return 2
    try:
        code = fn(rest)
    except BrokenPipeError:
        # the reader went away (``skillworks ablate --list | head``): stop quietly, as Unix tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
