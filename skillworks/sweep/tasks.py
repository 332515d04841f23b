"""Sweep tasks: one (variant, seed) run, executed in a worker process (local or Ray).

:func:`execute` runs a :class:`Task` in a fresh ``seed_<s>.partial-<id>`` folder and renames
it into place once ``result.json`` is written; a worker that does not see the sweep folder
(no shared filesystem) runs in a temporary folder and ships its files back.

Keywords: the example's function is called as ``run(config, run_dir, **keywords)`` where
``keywords`` holds ``progress=False`` and ``tensorboard=<the sweep's choice>`` — each only
when the function has a parameter of that name that can be passed by keyword (a
``module:function`` of one's own need not take them; a function that does not take
``tensorboard`` writes whatever it writes, so ``--no-tensorboard`` cannot turn it off).
"""

from __future__ import annotations

import inspect
import json
import os
import shutil
import sys
import tempfile
import time
import traceback
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..processes import worker_initializer
from .spec import resolve_example

__all__ = ["RESERVED", "Task", "execute", "failure", "keywords", "worker_init"]

RESERVED = ("variant", "seed", "attempts", "seconds")


def _split_result(result: Any, partial: Path, final: Path) -> tuple[dict[str, Any], dict[str, list]]:
    """Scalars (table columns) and 1-D numeric curves of a run's returned dict.

    Nested dicts are flattened to ``outer.inner`` keys; keys that clash with the runner's own
    columns (:data:`RESERVED`) become ``result.<key>``; other values (lists of dicts, …) are
    left out. Paths inside the partial folder are rewritten to the final folder.
    """
    if not isinstance(result, dict):
        raise TypeError(f"run() must return a dict, got {type(result).__name__}")
    scalars, curves = {}, {}

    def visit(prefix: str, value: Any) -> None:
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, dict):
            for k, v in value.items():
                visit(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(value, (bool, int, float, str)):
            if isinstance(value, str) and value.startswith(str(partial)):
                value = str(final) + value[len(str(partial)):]
            scalars[f"result.{prefix}" if prefix in RESERVED else prefix] = value
        elif isinstance(value, (list, tuple, np.ndarray)):
            array = np.asarray(value)
            if array.ndim == 1 and array.size and array.dtype.kind in "biuf":
                curves[prefix] = array.astype(float).tolist()

    visit("", result)
    return scalars, curves


def worker_init(parent_pid: int | None = None) -> None:
    """Worker set-up: end with the runner (:func:`skillworks.processes.worker_initializer`), one thread per library."""
    worker_initializer(os.getppid() if parent_pid is None else parent_pid)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@dataclass(frozen=True)
class Task:
    """One run of a sweep: the example, the (variant, seed), the config's fields, where, which attempt,
    and whether the run writes TensorBoard events (passed as ``tensorboard=`` when ``run`` takes it)."""

    example: str
    variant: str
    seed: int
    fields: dict[str, Any]
    sweep_dir: str
    sweep_id: str
    attempt: int
    tensorboard: bool = True


def keywords(run: Any, **candidates: Any) -> dict[str, Any]:
    """The ``candidates`` that ``run`` takes by keyword: those naming one of its parameters (not positional-only)."""
    params = inspect.signature(run).parameters
    return {name: value for name, value in candidates.items()
            if name in params and params[name].kind not in (inspect.Parameter.POSITIONAL_ONLY,
                                                             inspect.Parameter.VAR_POSITIONAL)}


def failure(task: Task, error: str, trace: str = "") -> dict[str, Any]:
    """The reply of a failed attempt at ``task``: ``{"ok": False, "variant", "seed", "attempt", "error", "traceback"}``."""
    return {"ok": False, "variant": task.variant, "seed": task.seed, "attempt": task.attempt,
            "error": error, "traceback": trace}


def execute(task: Task) -> dict[str, Any]:
    """Run one (variant, seed) in a fresh partial folder; rename it into place when done.

    Returns ``{"ok": True, "record": ..., "files": None | {relpath: bytes}}`` or
    ``{"ok": False, "error": str, "traceback": str}``; never raises for a failing run.
    """
    started = time.perf_counter()
    sweep_dir = Path(task.sweep_dir)
    final = sweep_dir / "runs" / task.variant / f"seed_{task.seed}"
    shared = _same_sweep(sweep_dir, task.sweep_id)
    if shared:
        partial = final.with_name(f"{final.name}.partial-{uuid.uuid4().hex[:12]}")
    else:  # a node that does not see the sweep folder: run in a temp dir, ship the files back
        partial = Path(tempfile.mkdtemp(prefix=f"skillworks-{task.variant}-{task.seed}-"))
    try:
        run, config_cls = resolve_example(task.example)
        config = config_cls(**task.fields)
        partial.mkdir(parents=True, exist_ok=True)
        kwargs = keywords(run, progress=False, tensorboard=task.tensorboard)
        t0 = time.perf_counter()
        result = run(config, partial, **kwargs)
        seconds = time.perf_counter() - t0
        scalars, curves = _split_result(result, partial, final)
        record = {"variant": task.variant, "seed": task.seed, "attempts": task.attempt,
                  "seconds": seconds, "scalars": scalars, "curves": curves}
        (partial / "result.json").write_text(json.dumps(record) + "\n", encoding="utf-8")
        files = None
        if shared:
            try:
                os.rename(partial, final)
            except OSError:  # a previous runner's worker finished it first: same seed, same numbers
                shutil.rmtree(partial, ignore_errors=True)
        else:
            files = {str(p.relative_to(partial)): p.read_bytes() for p in sorted(partial.rglob("*")) if p.is_file()}
            shutil.rmtree(partial, ignore_errors=True)
        record["overhead_seconds"] = time.perf_counter() - started - seconds
        return {"ok": True, "record": record, "files": files}
    except Exception as e:  # reported to the runner, which records and retries
        shutil.rmtree(partial, ignore_errors=True)
        return failure(task, f"{type(e).__name__}: {e}", traceback.format_exc())


def _same_sweep(sweep_dir: Path, sweep_id: str) -> bool:
    try:
        return json.loads((sweep_dir / "sweep_id").read_text()).get("id") == sweep_id
    except (OSError, ValueError):
        return False
