"""Ablation-runner benchmark: the hallway suite's wall time and the runner's overhead per run.

Figures, from one run of the built-in ``hallway-options`` suite (5 variants × 10 seeds,
skillworks/experiments/ablations.py) on the local backend with 2 worker processes (both cores busy),
into a fresh temporary sweep folder:

* ``hallway_suite_seconds`` — wall-clock seconds of the whole sweep: validation, pool
  start, the 50 runs, per-run rows, and the final plots and summary.md.
* ``runner_overhead_fraction`` — Σ runner overhead / Σ run time over the 50 runs, where a
  run's time is its ``run(config, run_dir)`` call and its overhead is everything else the
  runner spends on it: forking its worker process, resolving the example, building the
  config, writing result.json, renaming the folder, sending the reply back, and the
  runner writing its row.

Also printed (not figures): the CPU seconds of runner + workers (what the sweep would take
on two otherwise idle cores is about half of it), and the end-to-end fraction ``2 · wall / Σ run time − 1``, which adds
pool start-up, load imbalance at the tail, the final plots and any load from other processes.
No peer: null.

Usage: ``python -m benchmarks.bench_ablations`` (no arguments).
"""

from __future__ import annotations

import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._report import emit

from skillworks.experiments.ablations import suite
from skillworks.sweep import Sweep

SUITE = "hallway-options"
SEEDS = 10
WORKERS = 2


def _cpu() -> float:
    """User + system CPU seconds of this process and its reaped children (the pool's workers)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    spec = suite(SUITE, seeds=SEEDS)
    with tempfile.TemporaryDirectory(prefix="bench-ablations-") as tmp:
        cpu0 = _cpu()
        t0 = time.perf_counter()
        report = Sweep(spec, Path(tmp) / "sweep", workers=WORKERS, progress=False).run()
        wall = time.perf_counter() - t0
        cpu = _cpu() - cpu0
    if report["failed"]:
        raise SystemExit(f"suite runs failed: {report['errors']}")
    timings = np.array(report["timings"])
    run_s, over_s = timings[:, 0], timings[:, 1]
    fraction = float(over_s.sum() / run_s.sum())
    end_to_end = WORKERS * wall / run_s.sum() - 1
    print(f"suite {SUITE}: {len(spec.variants)} variants × {len(spec.seeds)} seeds = {report['finished']} runs, "
          f"{WORKERS} workers")
    print(f"  CPU {cpu:.1f} s (runner + workers): {cpu / WORKERS:.1f} s on {WORKERS} otherwise idle cores")
    print(f"  wall {wall:.1f} s; run() time per run median {np.median(run_s):.2f} s "
          f"(min {run_s.min():.2f}, max {run_s.max():.2f}), total {run_s.sum():.1f} s")
    print(f"  runner overhead per run median {np.median(over_s) * 1e3:.1f} ms, "
          f"{fraction:.2%} of run time; end-to-end (incl. pool start, tail, plots) {end_to_end:.1%}")
    emit("hallway_suite_seconds", round(wall, 2), "s")
    emit("runner_overhead_fraction", round(fraction, 5), "fraction")


if __name__ == "__main__":
    main()
