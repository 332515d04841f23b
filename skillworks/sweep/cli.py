"""The sweep command line: ``python -m skillworks.sweep FILE`` (``skillworks ablate`` adds the suites).

A sweep file (TOML or JSON) names the example, base overrides, variants and seeds::

    name = "my-hallway"                                    # optional; in the default folder's name
    example = "skillworks.experiments.ablations:hallway"   # or "hallway", or "package.module:function"
    seeds = 10                                             # the sweep's seeds: range(10), or [0, 3, 7]
    [base]
    episodes = 200
    [variants.A]
    option_sets = ["A"]
    [variants.H]
    option_sets = ["H"]

Every key is checked against the example's config dataclass before anything runs.
``--out`` names the sweep folder (default ``runs/<command>-<name>-<time>``, or
``runs/<command>-<time>`` for a sweep without a name); running again with the same ``--out``
resumes an interrupted sweep.  ``results.csv``, ``plots/`` and ``summary.md`` are in the folder.
Each cell's run folder gets TensorBoard events unless ``--no-tensorboard``
(:class:`~skillworks.sweep.runner.Sweep`: only cells whose function takes ``tensorboard=``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro

from worlds.validation import check, declare_fields, integer, real

from ..commands import UsageError, check_workers, command_main, doc_summary, out_folder, parse
from ..runs import RunFolderError
from .runner import Interrupted, Sweep
from .spec import SweepConfigError, SweepSpec, load_spec
from .summary import summarize

__all__ = ["SweepArgs", "with_seeds", "run_spec", "main"]


@declare_fields()
@dataclass
class SweepArgs:
    """Run a sweep (variants × seeds) of an experiment: resumable, on local processes (default) or on
    Ray; writes results.csv, plots with 95% bands and summary.md."""

    spec: Annotated[str | None, tyro.conf.Positional, tyro.conf.arg(metavar="FILE")] = None
    """Sweep file (.toml or .json)."""
    out: Annotated[Path | None, tyro.conf.arg(metavar="DIR")] = None
    """Sweep folder (default runs/<command>-<sweep name>-<time>); an existing one resumes the sweep it holds."""
    backend: Literal["local", "ray"] = "local"
    """local: worker processes on this machine; ray: one Ray task per run."""
    workers: int | None = None
    """Parallel runs (default: the CPU count)."""
    ray_address: str | None = None
    """Existing Ray cluster, e.g. auto or ray://head:10001 (default: start Ray on this machine)."""
    summarize: bool = False
    """Only write plots and summary.md from what the --out folder holds (partial sweeps too)."""
    seeds: int | None = None
    """Number of the sweep's seeds, each cell running one (overrides the spec's)."""
    seed: int | None = None
    """First seed: the seeds become seed, seed+1, … (overrides the spec's)."""
    quiet: bool = False
    """No progress bar."""
    tensorboard: bool = True
    """Write TensorBoard scalars into every cell's run folder (when its function takes ``tensorboard=``; needs the
    tensorboard package)."""
    timeout: float | None = None
    """Seconds a run may take; one still going is stopped and recorded as a failed attempt (default: no limit)."""

    def __post_init__(self):
        if self.workers is not None:  # a Ray cluster may have more cores than this machine
            self.workers = (check_workers(self.workers, "ablate") if self.backend == "local"
                            else check(self.workers, integer(ge=1), "workers", "ablate"))
        if self.timeout is not None:
            self.timeout = check(self.timeout, real(gt=0), "timeout", "ablate")
        if self.seeds is not None and self.seeds < 1:
            raise ValueError(f"--seeds must be ≥ 1, got {self.seeds}")


def with_seeds(spec: SweepSpec, seeds: int | None, seed: int | None) -> SweepSpec:
    """``spec`` with ``seeds`` seeds from ``seed`` on (either left ``None`` keeps the spec's count / starts at 0)."""
    if seeds is None and seed is None:
        return spec
    start = seed or 0
    n = seeds if seeds is not None else len(spec.seeds)
    return SweepSpec.from_dict({**spec.to_dict(), "seeds": list(range(start, start + n))},
                               source=spec.name or "sweep")


def run_spec(spec: SweepSpec, args: SweepArgs, command: str) -> int:
    """Run (or with ``--summarize`` only summarise) ``spec`` as ``args`` say; the exit status."""
    if args.summarize:
        if args.out is None:
            raise UsageError("--summarize reads a sweep folder: give it with --out")
        print(summarize(args.out))
        return 0
    out = out_folder(args.out, f"{command}-{spec.name}" if spec.name else command)
    sweep = Sweep(spec, out, backend=args.backend, workers=args.workers, ray_address=args.ray_address,
                  progress=not args.quiet, tensorboard=args.tensorboard, timeout=args.timeout)
    try:
        report = sweep.run()
    except (KeyboardInterrupt, Interrupted):
        print(f"\n[sweep] interrupted; run it again with --out {out} to resume", file=sys.stderr)
        return 130
    print(report["summary"])
    print(f"[sweep] {report['finished']}/{report['total']} runs in {out}")
    for key in report["failed"]:
        print(f"[sweep] FAILED {key[0]} seed {key[1]}: {report['errors'][key]}", file=sys.stderr)
    return 1 if report["failed"] else 0


def main(argv: list[str] | None = None) -> int:
    """``python -m skillworks.sweep FILE [--out DIR] [--backend ray] [--summarize] ...``."""
    prog = "python -m skillworks.sweep"

    def body(argv: list[str]) -> int:
        args = parse(SweepArgs, argv, prog, doc_summary(SweepArgs.__doc__))
        if args.spec is None:
            raise UsageError("give a sweep file (.toml or .json)")
        try:
            return run_spec(with_seeds(load_spec(args.spec), args.seeds, args.seed), args, "sweep")
        except (SweepConfigError, RunFolderError) as e:
            raise UsageError(str(e)) from None

    return command_main(prog, body, argv)


if __name__ == "__main__":
    sys.exit(main())
