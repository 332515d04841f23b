"""The ``skillworks`` command: examples, ablation sweeps, benchmarks and episode videos.

Each subcommand hands its arguments to the ``main(argv)`` of a module, so
``skillworks hallway --help`` is the hallway example's own help::

    skillworks hallway [...]        examples/hallway.py   (four-room options replication)
    skillworks kitchen [...]        examples/kitchen.py   (kitchen skills and options)
    skillworks ablate  CONFIG|SUITE examples/ablations.py (sweeps: variants × seeds, resumable, Ray)
    skillworks bench   [NAME ...]   benchmarks/bench_*.py (list with --list)
    skillworks render  WORLD        one episode of a world written as a GIF
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import os
import subprocess
import sys
from pathlib import Path
from typing import Callable

__all__ = ["main", "bench_main", "render_main", "COMMANDS"]

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ROOT / "benchmarks"

COMMANDS: dict[str, tuple[str, str]] = {
    "hallway": ("examples.hallway", "four-room hallway options: planning and SMDP Q-learning curves"),
    "kitchen": ("examples.kitchen", "kitchen world: learned skills composed by options"),
    "ablate": ("examples.ablations", "run an ablation sweep (built-in suite or TOML/JSON file); resumable"),
    "bench": ("examples.cli:bench_main", "list or run the benchmarks (benchmarks/bench_*.py)"),
    "render": ("examples.cli:render_main", "write one episode of a world to a GIF"),
}


class CommandUnavailable(RuntimeError):
    """A subcommand whose module is not part of this installation."""


def _load(target: str) -> Callable[[list[str]], int | None]:
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if e.name == module_name:
            path = module_name.replace(".", "/") + ".py"
            raise CommandUnavailable(f"{path} is not in this installation, so this command is not "
                                     "available yet") from None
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
               "  skillworks ablate --list                   # built-in ablation suites\n"
               "  skillworks ablate hallway-options --seeds 10\n"
               "  skillworks ablate my_sweep.toml --backend ray --ray-address auto\n"
               "  skillworks ablate my_sweep.toml --summarize   # plots/tables of a partial sweep\n"
               "  skillworks bench gridworld\n"
               "  skillworks render worlds/FourRooms-v0 --out episode.gif")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``skillworks`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _top_parser()
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        close = difflib.get_close_matches(command, list(COMMANDS), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        print(f"skillworks: unknown command {command!r}{hint} (commands: {', '.join(COMMANDS)})", file=sys.stderr)
        return 2
    try:
        fn = _load(COMMANDS[command][0])
    except CommandUnavailable as e:
        print(f"skillworks {command}: {e}", file=sys.stderr)
        return 2
    saved = sys.argv[0]
    sys.argv[0] = f"skillworks {command}"  # argparse in the delegate shows this as its prog
    try:
        code = fn(rest)
    finally:
        sys.argv[0] = saved
    return code if isinstance(code, int) else 0  # a main() may return its summary instead of a code


# --------------------------------------------------------------------------- bench

def _benchmarks() -> dict[str, Path]:
    return {p.stem[len("bench_"):]: p for p in sorted(BENCHMARKS.glob("bench_*.py"))}


def _doc_line(path: Path) -> str:
    """First line of a benchmark script's docstring (what it measures), else its path."""
    import ast

    try:
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
    except (SyntaxError, UnicodeDecodeError):
        doc = None
    return doc.strip().splitlines()[0] if doc else str(path)


def bench_main(argv: list[str] | None = None) -> int:
    """``skillworks bench [--list] [NAME ...]``: run benchmark scripts (all when no NAME)."""
    parser = argparse.ArgumentParser(
        prog="skillworks bench", description="Run benchmarks/bench_NAME.py scripts; each prints a report "
        "and one JSON line per figure. With no NAME, runs them all in turn.")
    parser.add_argument("names", nargs="*", metavar="NAME", help="benchmark name, e.g. gridworld")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    args = parser.parse_args(argv)
    found = _benchmarks()
    if not found:
        print(f"skillworks bench: no benchmarks found in {BENCHMARKS} (they ship with the source tree, "
              "not the wheel)", file=sys.stderr)
        return 2
    if args.list:
        for name, path in found.items():
            print(f"{name:20s} {_doc_line(path)}")
        return 0
    names = [n.removeprefix("bench_").removesuffix(".py") for n in args.names] or list(found)
    unknown = [n for n in names if n not in found]
    if unknown:
        parser.error(f"unknown benchmark(s) {unknown}; available: {', '.join(found)}")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    failed = []
    for name in names:
        print(f"== bench {name} ==", flush=True)
        if subprocess.call([sys.executable, str(found[name])], cwd=ROOT, env=env) != 0:
            failed.append(name)
    if failed:
        print(f"skillworks bench: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


# --------------------------------------------------------------------------- render

def _world_id(name: str) -> str:
    import gymnasium as gym

    import worlds  # noqa: F401  (registers the worlds)

    ids = sorted(k for k in gym.registry if k.startswith("worlds/"))
    if name in gym.registry:
        return name
    for candidate in (f"worlds/{name}", f"worlds/{name}-v0"):
        if candidate in gym.registry:
            return candidate
    close = difflib.get_close_matches(name, ids + [i.split("/")[1].rsplit("-", 1)[0] for i in ids], n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ValueError(f"unknown world {name!r}{hint}; registered: {', '.join(ids)}")


def render_main(argv: list[str] | None = None) -> int:
    """``skillworks render WORLD [--out FILE] [--seed S] [--max-steps N] [--policy MOD:FACTORY]``."""
    parser = argparse.ArgumentParser(
        prog="skillworks render", description="Run one episode of a registered world and write it as a GIF "
        "(or MP4 with imageio-ffmpeg). The default policy takes uniformly random actions (seeded).")
    parser.add_argument("world", help="world id or short name, e.g. worlds/FourRooms-v0 or FourRooms")
    parser.add_argument("--out", default="episode.gif", help="output file (default episode.gif)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument("--max-steps", type=int, default=500, help="step limit (default 500)")
    parser.add_argument("--fps", type=float, default=None, help="frames per second (default: the world's)")
    parser.add_argument("--policy", default="random",
                        help="'random' or MODULE:FACTORY, a function env -> policy (obs -> action or .act)")
    args = parser.parse_args(argv)
    if args.max_steps < 1:
        parser.error(f"--max-steps must be ≥ 1, got {args.max_steps}")
    import gymnasium as gym

    try:
        world = _world_id(args.world)
        from worlds.render import record_episode
    except (ValueError, ImportError) as e:
        print(f"skillworks render: {e}", file=sys.stderr)
        return 2
    env = gym.make(world, render_mode="rgb_array")
    try:
        if args.policy == "random":
            env.action_space.seed(args.seed)
            policy = lambda obs: env.action_space.sample()  # noqa: E731
        else:
            module_name, _, factory = args.policy.partition(":")
            if not factory:
                parser.error("--policy must be 'random' or MODULE:FACTORY")
            policy = getattr(importlib.import_module(module_name), factory)(env)
        info = record_episode(env, policy, args.out, seed=args.seed, max_steps=args.max_steps, fps=args.fps)
    finally:
        env.close()
    print(f"wrote {info['path']}: {info['length']} steps, return {info['return']:.3g}"
          + (" (terminated)" if info["terminated"] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
