"""Sweep backends: where the tasks run — local worker processes, or Ray tasks.

``local`` (default) keeps ``workers`` forked processes, each fed one run at a time, so a
worker that dies is charged to the run it was running and replaced; ``ray`` submits each
run as a one-CPU Ray task, against ``ray.init()`` on this machine or an existing cluster,
and lets Ray re-run a task whose worker process or node died (at most
:data:`RAY_MAX_RETRIES` times) while an exception raised by the run itself is never
retried by Ray: it comes back as the runner's failed attempt, as with ``local``.
Both have ``submit(task)``, ``wait() -> replies``, ``pending`` and ``close(abort)``.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from pathlib import Path
from urllib.parse import urlsplit
from typing import Any

from worlds.validation import LIMITS, declare, integer, max_workers, optional, real

from .spec import SweepConfigError
from .tasks import Task, execute, failure, worker_init

__all__ = ["RAY_MAX_RETRIES", "RAY_CONNECT_TIMEOUT", "LocalBackend", "RayBackend", "check_ray_address"]

RAY_MAX_RETRIES = 3
"""Times Ray re-runs a task whose worker died (system failure: killed worker, lost node) before
the runner is told the attempt failed: Ray's ``max_retries`` task option (Ray documentation,
"Task Fault Tolerance", docs.ray.io/en/latest/ray-core/fault_tolerance/tasks.html)."""

RAY_CONNECT_TIMEOUT = 5.0
"""Seconds :func:`check_ray_address` waits for a TCP connection to a cluster's address."""

RAY_TOKEN_HINT = ("Ray 2.61+ authenticates every cluster with a token: run `ray get-auth-token --generate` on the "
                  "head before `ray start`, and give every node and client the same token (~/.ray/auth_token, "
                  "or RAY_AUTH_TOKEN)")


def check_ray_address(address: str | None, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """A :class:`SweepConfigError` naming ``address`` when nothing accepts a TCP connection there.

    ``ray.init(address="host:port")`` retries a cluster that is not there for minutes, so
    ``host:port`` and ``ray://host:port`` are tried first with a plain socket for ``timeout``
    seconds.  ``None`` (start Ray here) and ``auto`` (Ray finds the cluster of this machine,
    and says at once when there is none) are left to Ray.
    """
    if address is None or address == "auto":
        return
    parts = urlsplit(address if "://" in address else f"ray://{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise SweepConfigError(f"--ray-address {address!r} is not host:port, ray://host:port or auto")
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        raise SweepConfigError(f"no Ray cluster at {address}: {e.strerror or type(e).__name__} "
                               f"(is `ray start --head` running there?)") from None


def _preimport() -> None:
    """Import the plotting stack (the runner needs it for the summary) and TensorBoard's writer
    once in the runner, so forked workers share them instead of importing them per worker."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401
        import scipy.special  # noqa: F401
    except ImportError:
        pass
    try:  # run folders write TensorBoard events when it is installed
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        pass


def _worker_loop(conn, parent_pid: int) -> None:
    """Body of a local worker process: run the tasks sent down its pipe until the pipe closes."""
    worker_init(parent_pid)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:                   # the runner is done with this worker
            return
        conn.send(execute(task))


class LocalBackend:
    """``workers`` long-lived processes (forked on Linux), each fed one run at a time through its own pipe.

    Each worker runs one task at a time, so a worker that dies (segfault, ``os._exit``, out
    of memory) identifies exactly the run that killed it: that run alone is charged a
    failed attempt and the worker is replaced. Workers end with the runner
    (:mod:`skillworks.processes`: ``PR_SET_PDEATHSIG`` on Linux, else a watchdog thread).
    A run still going ``timeout`` seconds after it was sent is stopped with its worker (SIGKILL)
    and charged a failed attempt that says so; the worker is replaced.
    """

    @declare(workers=integer(ge=1, le=max_workers()),  # more processes than cores only slow a sweep down
             timeout=optional(real(gt=0)))
    def __init__(self, workers: int, timeout: float | None = None):
        import multiprocessing as mp
        from multiprocessing.connection import wait

        _preimport()
        self._ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        self._wait = wait
        self._queue: list[Task] = []
        self._idle: list[tuple[Any, Any]] = [self._spawn() for _ in range(workers)]
        self._busy: dict[Any, tuple[Any, Task, float]] = {}   # pipe end → (process, task, sent at)
        self.timeout = timeout

    def _spawn(self) -> tuple[Any, Any]:
        ours, theirs = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=_worker_loop, args=(theirs, os.getpid()), daemon=True, name="sweep-worker")
        process.start()
        theirs.close()                     # the worker holds the only other end: EOF when it dies
        return process, ours

    def submit(self, task: Task) -> None:
        self._queue.append(task)
        self._fill()

    def _fill(self) -> None:
        while self._queue and self._idle:
            process, conn = self._idle.pop()
            task = self._queue.pop(0)
            conn.send(task)
            self._busy[conn] = (process, task, time.perf_counter())

    def wait(self) -> list[dict[str, Any]]:
        out = []
        ready = self._wait(list(self._busy), timeout=self._time_left())
        if not ready:                      # the timeout passed: stop the runs that are over it
            out = [self._stop(conn) for conn, (_, _, sent) in list(self._busy.items())
                   if time.perf_counter() - sent >= self.timeout]
        for conn in ready:
            process, task, sent = self._busy.pop(conn)
            try:
                reply = conn.recv()
            except (EOFError, OSError):
                reply = None
            if reply is None:              # the worker died with this task: charge it, replace the worker
                conn.close()
                process.join()
                code = process.exitcode
                why = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                reply = failure(task, f"worker process died ({why}) without a result")
                self._idle.append(self._spawn())
            else:
                if reply["ok"]:            # overhead: from sending the task to its reply, less the run
                    record = reply["record"]
                    record["overhead_seconds"] = time.perf_counter() - sent - record["seconds"]
                self._idle.append((process, conn))
            out.append(reply)
        self._fill()
        return out

    def _time_left(self) -> float | None:
        """Seconds until the oldest busy run reaches the timeout (``None``: no timeout, wait for a reply)."""
        if self.timeout is None or not self._busy:
            return None
        oldest = min(sent for _, _, sent in self._busy.values())
        return max(0.0, oldest + self.timeout - time.perf_counter())

    def _stop(self, conn: Any) -> dict[str, Any]:
        """Kill the worker of a run over the timeout, replace it, and reply that run's failure."""
        process, task, _ = self._busy.pop(conn)
        process.kill()
        process.join()
        conn.close()
        self._idle.append(self._spawn())
        return failure(task, f"the run took longer than the timeout of {self.timeout:g} s; its worker was stopped")

    @property
    def pending(self) -> int:
        return len(self._busy) + len(self._queue)

    def close(self, abort: bool = False) -> None:
        self._queue.clear()
        workers = list(self._idle) + [(p, c) for c, (p, _, _) in self._busy.items()]
        for process, conn in workers:
            if abort:
                process.kill()
            else:                          # not EOF: later forks hold copies of this pipe end
                try:
                    conn.send(None)
                except OSError:
                    pass
            conn.close()
        for process, _ in workers:
            process.join()
        self._idle, self._busy = [], {}


class RayBackend:
    """Ray tasks (one CPU each) against ``ray.init()`` locally or an existing cluster ``address``.

    A task whose worker process dies (SIGKILL, out of memory, lost node) is re-run by Ray up
    to ``max_retries`` times (``max_retries`` task option); an exception of the run never
    reaches Ray (:func:`~skillworks.sweep.tasks.execute` returns it as a failed reply) and
    ``retry_exceptions=False`` keeps Ray from re-running anything else that raises. Each
    submitted run is one object reference and yields one reply, however often Ray re-ran it,
    and a re-run that finds the run folder already in place leaves it alone
    (:func:`~skillworks.sweep.tasks.execute`): a re-run never adds a second row.
    """

    @declare(workers=optional(integer(ge=1, le=LIMITS["size"])), max_retries=integer(ge=0, le=100),
             timeout=optional(real(gt=0)))
    def __init__(self, workers: int | None, address: str | None, max_retries: int = RAY_MAX_RETRIES,
                 timeout: float | None = None):
        try:
            import ray
        except ImportError:
            raise SweepConfigError("--backend ray needs Ray: pip install 'skillworks[ray]'") from None
        self._ray = ray
        self.max_retries = max_retries
        self._owns = not ray.is_initialized()
        if self._owns:
            root = str(Path(__file__).resolve().parents[2])
            path = os.pathsep.join([root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
            kwargs: dict[str, Any] = {"runtime_env": {"env_vars": {"PYTHONPATH": path}}}
            if address:
                kwargs["address"] = address
            elif workers:
                kwargs["num_cpus"] = workers
            try:
                ray.init(log_to_driver=False, configure_logging=False, **kwargs)
            except ray.exceptions.AuthenticationError as e:
                where = f"the Ray cluster at {address}" if address else "Ray on this machine"
                raise SweepConfigError(f"{where}: token authentication failed ({RAY_TOKEN_HINT})") from e
        self._remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(execute)
        self._refs: dict[Any, Task] = {}
        self._sent: dict[Any, float] = {}
        self.timeout = timeout

    def submit(self, task: Task) -> None:
        ref = self._remote.remote(task)
        self._refs[ref], self._sent[ref] = task, time.perf_counter()

    def wait(self) -> list[dict[str, Any]]:
        left = None if self.timeout is None else max(
            0.0, min(self._sent.values()) + self.timeout - time.perf_counter())
        done, _ = self._ray.wait(list(self._refs), num_returns=1, timeout=left)
        out = []
        if not done:                       # the timeout passed: cancel the runs that are over it
            for ref in [r for r, sent in self._sent.items() if time.perf_counter() - sent >= self.timeout]:
                task = self._refs.pop(ref)
                del self._sent[ref]
                self._ray.cancel(ref, force=True)
                out.append(failure(task, f"the run took longer than the timeout of {self.timeout:g} s; it was "
                                         "cancelled"))
        for ref in done:
            task = self._refs.pop(ref)
            self._sent.pop(ref, None)
            try:
                out.append(self._ray.get(ref))
            except Exception as e:  # worker died more than max_retries times, or the task could not run
                out.append(failure(task, f"ray task failed (a dead worker's task is re-run at most "
                                         f"{self.max_retries} times): {type(e).__name__}: {e}"))
        return out

    @property
    def pending(self) -> int:
        return len(self._refs)

    def close(self, abort: bool = False) -> None:
        if abort:
            for ref in list(self._refs):
                self._ray.cancel(ref, force=True)
        if self._owns:
            self._ray.shutdown()
