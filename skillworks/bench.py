"""``skillworks bench [NAME ...]``: run the benchmark scripts of a source checkout.

The benchmarks (``benchmarks/bench_<name>.py``, side by side with the peers, one JSON line
per figure) ship with the source, not the wheel: they are looked for in the current
directory, the folders above it, and the checkout this package was installed from.  Each
runs in its own process from the checkout's root (one that ends with this one:
:mod:`skillworks.processes`); its report is echoed (unless
``--quiet``) and kept in ``<out>/<name>.log``, its figures in ``<out>/figures.jsonl``.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro
from tqdm.auto import tqdm

from worlds.validation import declare_fields

from .commands import UsageError, command_main, doc_summary, out_folder, parse, plain_text
from .processes import popen, terminate_on_sigterm

__all__ = ["BenchArgs", "find_benchmarks", "main"]

SOURCE_ROOT = Path(__file__).resolve().parents[1]
"""The folder above the installed package: a source checkout's root for an editable install."""


@declare_fields()
@dataclass
class BenchArgs:
    """The ``skillworks bench`` command line."""

    names: Annotated[tuple[str, ...], tyro.conf.Positional, tyro.conf.arg(metavar="NAME")] = ()
    """Benchmarks to run, e.g. gridworld (default: all of them, in turn)."""
    list_benchmarks: Annotated[bool, tyro.conf.arg(name="list")] = False
    """List the benchmarks and exit."""
    out: Annotated[Path | None, tyro.conf.arg(metavar="DIR")] = None
    """Folder of the reports and figures (default runs/bench-<time>)."""
    quiet: bool = False
    """No progress bar, and do not echo the reports (they are still written to the folder)."""


def find_benchmarks(start: Path | None = None) -> Path | None:
    """The ``benchmarks/`` folder of a source checkout: in ``start`` (the current directory) or
    a folder above it, else next to the installed package; ``None`` when there is none (a wheel)."""
    start = Path.cwd() if start is None else start
    for folder in [start, *start.resolve().parents, SOURCE_ROOT]:
        if any((folder / "benchmarks").glob("bench_*.py")):
            return folder / "benchmarks"
    return None


def _doc_line(path: Path) -> str:
    """First line of a benchmark script's docstring (what it measures), else its path."""
    try:
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
    except (SyntaxError, UnicodeDecodeError):
        doc = None
    return plain_text(doc.strip().splitlines()[0]) if doc else str(path)


def _run_one(path: Path, log: Path, figures: Path, echo: bool) -> int:
    """Run one benchmark as ``python -m benchmarks.<name>`` from its checkout's root; tee its stdout to ``log``,
    its JSON figure lines to ``figures``."""
    root = path.parent.parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    command = [sys.executable, "-m", f"{path.parent.name}.{path.stem}"]
    with open(log, "w", encoding="utf-8") as report, open(figures, "a", encoding="utf-8") as figs, \
            popen(command, cwd=root, env=env, stdout=subprocess.PIPE, text=True) as proc, \
            terminate_on_sigterm(proc.terminate):  # the script (and its workers) end with us
        for line in proc.stdout:
            report.write(line)
            if echo:
                tqdm.write(line.rstrip("\n"))   # above the progress bar, on stdout
            try:
                record = json.loads(line)
            except ValueError:
                continue
            if isinstance(record, dict) and "figure" in record:
                figs.write(json.dumps(record) + "\n")
    return proc.returncode


def _bench(args: BenchArgs) -> int:
    folder = find_benchmarks()
    if folder is None:
        raise UsageError("no benchmarks here: they ship with the source, not the wheel; clone the Skillworks "
                         "repository and run `skillworks bench` inside it")
    found = {p.stem[len("bench_"):]: p for p in sorted(folder.glob("bench_*.py"))}
    if args.list_benchmarks:
        for name, path in found.items():
            print(f"{name:20s} {_doc_line(path)}")
        return 0
    names = [n.removeprefix("bench_").removesuffix(".py") for n in args.names] or list(found)
    unknown = [n for n in names if n not in found]
    if unknown:
        raise UsageError(f"unknown benchmark(s) {unknown}; available: {', '.join(found)}")
    out = out_folder(args.out, "bench")
    out.mkdir(parents=True, exist_ok=True)
    failed = []
    bar = tqdm(names, desc="benchmarks", unit="benchmark", disable=args.quiet)
    for i, name in enumerate(bar, 1):
        bar.set_postfix_str(name)
        tqdm.write(f"== bench {name} ({i}/{len(names)}): {_doc_line(found[name])} ==")
        if _run_one(found[name], out / f"{name}.log", out / "figures.jsonl", echo=not args.quiet) != 0:
            failed.append(name)
    bar.close()
    print(f"bench reports in {out}")
    if failed:
        print(f"skillworks bench: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """``skillworks bench [--list] [NAME ...] [--out DIR] [--quiet]``."""
    prog = "skillworks bench"
    return command_main(prog, lambda argv: _bench(parse(BenchArgs, argv, prog, doc_summary(__doc__))), argv)


if __name__ == "__main__":
    sys.exit(main())
