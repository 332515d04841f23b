"""The sweep runner: :class:`Sweep` runs a :class:`~skillworks.sweep.spec.SweepSpec` into its folder.

Resuming is exact: a run executes in ``seed_<s>.partial-<id>``, is renamed to ``seed_<s>``
once ``result.json`` is written, and only then gets its row; a re-started sweep drops
partial folders, adopts finished folders that lack a row, and runs what is missing — so a
SIGTERM/SIGKILL of the runner neither loses nor duplicates a row.  Failed attempts are
retried up to the spec's ``retries``.  One sweep at a time per folder: the runner holds the
folder's lock (:class:`~skillworks.runs.RunFolder`) for the whole run, so a second sweep
started into it is refused at once (:class:`~skillworks.runs.RunFolderLocked`).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import time
import uuid
from pathlib import Path
from typing import Any

from worlds.validation import declare, integer, max_workers, optional, real

from ..commands import check_workers
from ..runs import CsvLog, RunFolder
from .backends import LocalBackend, RayBackend, check_ray_address
from .spec import SweepConfigError, SweepSpec, init_fields
from .summary import summarize
from .tasks import Task

__all__ = ["Interrupted", "Sweep"]


class Interrupted(Exception):
    """The runner got SIGTERM (its workers are stopped; re-running resumes)."""


class Sweep:
    """Run a :class:`SweepSpec` into ``out``; resumable, retrying, local or Ray.

    ``tensorboard`` is passed to every cell's function that takes a ``tensorboard`` keyword
    (:func:`~skillworks.sweep.tasks.keywords`): ``True`` (the default) writes TensorBoard
    events into each run folder ``runs/<variant>/seed_<s>`` when tensorboard is importable.
    It is a choice of this run, not part of the spec: a resumed sweep may change it.
    ``timeout`` (seconds, default none) stops a run still going that long after it was sent
    and records a failed attempt that says so (it is retried like any other failure).
    ``workers`` may not exceed this machine's cores on the local backend.
    """

    @declare(workers=optional(integer(ge=1)), timeout=optional(real(gt=0)))
    def __init__(self, spec: SweepSpec, out: str | os.PathLike, backend: str = "local",
                 workers: int | None = None, ray_address: str | None = None, progress: bool = True,
                 tensorboard: bool = True, timeout: float | None = None):
        if backend not in ("local", "ray"):
            raise SweepConfigError(f"unknown backend {backend!r}; choose 'local' or 'ray'")
        if not isinstance(tensorboard, bool):
            raise TypeError(f"tensorboard must be a bool, got {type(tensorboard).__name__} {tensorboard!r}")
        self.spec, self.out = spec, Path(out)
        self.backend, self.ray_address, self.progress = backend, ray_address, progress
        self.tensorboard = tensorboard
        self.workers = workers or max(1, min(max_workers(), len(spec.seeds) * len(spec.variants)))
        if backend == "local":  # refused before the sweep folder is made
            check_workers(self.workers, "Sweep")
        self.timeout = timeout
        self.configs = spec.configs()  # every check happens here, before anything runs or is written

    def run(self) -> dict[str, Any]:
        """Run what is missing; write plots and summary.md.

        Returns ``finished``/``total`` counts, ``failed`` keys with their ``errors``, the
        ``summary`` Markdown, and ``timings``: ``(run seconds, runner overhead seconds)`` per
        run executed now (overhead = the worker's time outside ``run()`` plus the runner's
        handling of the result).
        """
        if self.backend == "ray":
            check_ray_address(self.ray_address)  # before anything is written: a wrong address is a config error
        # refuses another spec, and (lock on <out>/.lock, held until the end) a second sweep into this folder
        with RunFolder(self.out, self.spec.to_dict(), tensorboard=False):
            return self._run()

    def _run(self) -> dict[str, Any]:
        self._write_sweep_id()
        results = CsvLog(self.out / "results.csv")
        failures = CsvLog(self.out / "failures.csv")
        self._drop_partials()
        done = {(r["variant"], r["seed"]) for r in self._rows(results)}
        self._adopt(results, done)
        previous = {}
        for r in failures.rows():
            key = (str(r["variant"]), int(r["seed"]))
            previous[key] = max(previous.get(key, 0), int(r["attempt"]))
        todo = [key for key in self.configs if key not in done]
        failed: dict[tuple[str, int], str] = {}
        overhead = []
        if todo:
            self._loop(todo, results, failures, previous, failed, done, overhead)
            self._drop_partials()  # an attempt whose worker died mid-run leaves its partial folder
        summary = summarize(self.out)
        return {"finished": len(done), "total": len(self.configs), "failed": sorted(failed),
                "errors": failed, "summary": summary, "timings": overhead}

    def _loop(self, todo, results, failures, previous, failed, done, overhead) -> None:
        backend = (LocalBackend(self.workers, timeout=self.timeout) if self.backend == "local"
                   else RayBackend(self.workers, self.ray_address, timeout=self.timeout))
        attempts_left = {key: self.spec.retries + 1 for key in todo}
        sweep_id = self._sweep_id
        queue = list(todo)

        def submit(key):
            previous[key] = previous.get(key, 0) + 1
            backend.submit(Task(self.spec.example, key[0], key[1], init_fields(self.configs[key]),
                                 str(self.out.resolve()), sweep_id, previous[key], self.tensorboard))

        def on_term(signum, frame):
            raise Interrupted(signum)

        old = signal.signal(signal.SIGTERM, on_term) if _main_thread() else None
        bar = _progress(len(self.configs), len(done), self.progress)
        aborted = False
        try:
            for _ in range(min(len(queue), self.workers * 2)):
                submit(queue.pop(0))
            while backend.pending:
                for reply in backend.wait():
                    if reply["ok"]:
                        handled = time.perf_counter()
                        record = reply["record"]
                        key = (record["variant"], record["seed"])
                        if reply["files"] is not None:
                            self._materialise(key, reply["files"])
                        results.append(self._row(record))
                        done.add(key)
                        failed.pop(key, None)
                        # runner time spent on this run: in the worker around run(), and here
                        overhead.append((record["seconds"], record.get("overhead_seconds", 0.0)
                                         + time.perf_counter() - handled))
                        bar.update(1)
                    else:
                        key = (reply["variant"], reply["seed"])
                        self._record_failure(failures, reply)
                        attempts_left[key] -= 1
                        if attempts_left[key] > 0:
                            queue.insert(0, key)
                        else:
                            failed[key] = reply["error"]
                            bar.write(f"[sweep] {key[0]} seed {key[1]} failed after "
                                      f"{self.spec.retries + 1} attempt(s): {reply['error']}")
                            bar.update(1)
                    if queue:
                        submit(queue.pop(0))
        except (KeyboardInterrupt, Interrupted):
            aborted = True
            raise
        finally:
            bar.close()
            backend.close(abort=aborted)
            if old is not None:
                signal.signal(signal.SIGTERM, old)

    def _row(self, record: dict[str, Any]) -> dict[str, Any]:
        return {"variant": record["variant"], "seed": record["seed"], "attempts": record["attempts"],
                "seconds": record["seconds"], **record["scalars"]}

    @staticmethod
    def _rows(log: CsvLog) -> list[dict[str, Any]]:
        rows = log.rows()
        for r in rows:
            r["variant"] = str(r["variant"])
        return rows

    def _record_failure(self, failures: CsvLog, reply: dict[str, Any]) -> None:
        name = f"{reply['variant']}-seed{reply['seed']}-attempt{reply['attempt']}.txt"
        (self.out / "failures").mkdir(exist_ok=True)
        (self.out / "failures" / name).write_text(reply["traceback"] or reply["error"], encoding="utf-8")
        failures.append({"variant": reply["variant"], "seed": reply["seed"], "attempt": reply["attempt"],
                         "error": reply["error"].replace("\n", " ")[:500]})

    def _write_sweep_id(self) -> None:
        path = self.out / "sweep_id"
        if path.exists():
            self._sweep_id = json.loads(path.read_text())["id"]
        else:
            self._sweep_id = uuid.uuid4().hex
            path.write_text(json.dumps({"id": self._sweep_id}) + "\n")

    def _drop_partials(self) -> None:
        for partial in sorted((self.out / "runs").glob("*/seed_*.partial-*")):
            shutil.rmtree(partial, ignore_errors=True)

    def _adopt(self, results: CsvLog, done: set) -> None:
        """Finished run folders whose row was not written (killed in between): add the row."""
        for key in self.configs:
            if key in done:
                continue
            path = self.out / "runs" / key[0] / f"seed_{key[1]}" / "result.json"
            if path.exists():
                results.append(self._row(json.loads(path.read_text(encoding="utf-8"))))
                done.add(key)

    def _materialise(self, key: tuple[str, int], files: dict[str, bytes]) -> None:
        final = self.out / "runs" / key[0] / f"seed_{key[1]}"
        partial = final.with_name(f"{final.name}.partial-{uuid.uuid4().hex[:12]}")
        for rel, data in files.items():
            target = partial / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        try:
            os.rename(partial, final)
        except OSError:
            shutil.rmtree(partial, ignore_errors=True)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc="sweep", unit="run", disable=not enabled,
                dynamic_ncols=True, file=sys.stderr)
