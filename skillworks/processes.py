"""Worker processes that end with their parent: the one helper every pool and subprocess launcher uses.

Two halves:

* **In the child** — :func:`die_with_parent` asks Linux to send the child ``SIGTERM`` when
  its parent dies (``prctl(PR_SET_PDEATHSIG, SIGTERM)`` through ``ctypes``; the signal is
  sent when the *thread* that forked the child exits, which for our launchers is the main
  thread, i.e. the process).  Where ``prctl`` is not available (not Linux, no libc) a
  daemon watchdog thread polls ``os.getppid()`` once a second and exits the child when it
  changes (the parent died and the child was re-parented).  Either way a parent that died
  before the child got this far is caught by comparing ``os.getppid()`` with the pid the
  parent passed down.
* **In the parent** — :func:`process_pool` is a ``ProcessPoolExecutor`` whose workers run
  :func:`die_with_parent` first and which is shut down (pending futures cancelled, workers
  terminated, then killed) on any exception, ``SIGTERM`` included: the handler installed by
  :func:`terminate_on_sigterm` raises :class:`Terminated` (a ``SystemExit`` with status
  ``128 + signal``) in the main thread, so ``finally`` blocks and ``with`` exits run and
  what was written so far is kept.  :func:`popen` starts a subprocess that gets
  ``PR_SET_PDEATHSIG`` before it ``exec``s; on ``SIGTERM`` the launcher terminates it.

A ``SIGKILL`` of the parent cannot be handled by the parent: then only the children's
death signal (or the watchdog) ends them.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import subprocess
import sys
import threading
from concurrent.futures import ProcessPoolExecutor
from typing import Any
from collections.abc import Callable, Iterator, Sequence

__all__ = ["PR_SET_PDEATHSIG", "Terminated", "die_with_parent", "worker_initializer", "process_pool", "pool_map",
           "shutdown_pool", "terminate_on_sigterm", "popen"]

PR_SET_PDEATHSIG = 1
"""``prctl`` option (``<linux/prctl.h>``): the signal this process gets when its parent thread dies."""

_WATCHDOG_PERIOD_S = 1.0


class Terminated(SystemExit):
    """Raised in the main thread by the ``SIGTERM`` handler of :func:`terminate_on_sigterm` (status 128 + signal)."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(128 + int(signum))
        self.signum = int(signum)


@functools.cache
def _prctl() -> Callable[..., int] | None:
    """libc's ``prctl`` through ``ctypes`` (resolved once, before any fork), or ``None`` off Linux."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


def _set_pdeathsig(sig: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)``; ``False`` when it is not available here."""
    prctl = _prctl()
    return prctl is not None and prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def _watchdog(parent_pid: int, sig: int) -> None:
    """Fallback: a daemon thread that ends this process once its parent is gone."""
    stop = threading.Event()

    def watch() -> None:
        while not stop.wait(_WATCHDOG_PERIOD_S):
            if os.getppid() != parent_pid:
                _end_self(sig)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _end_self(sig: int) -> None:
    try:
        os.kill(os.getpid(), sig)
    finally:
        os._exit(128 + int(sig))


def die_with_parent(parent_pid: int | None = None, sig: int = signal.SIGTERM, watchdog: bool | None = None) -> bool:
    """Call in a child process: end it with ``sig`` when its parent dies.

    ``parent_pid`` is the parent's pid as the parent saw it (``os.getpid()`` before the
    fork); a child whose parent already died is ended at once.  Returns whether
    ``PR_SET_PDEATHSIG`` was set; if not (or with ``watchdog=True``) a watchdog thread polls
    ``os.getppid()``.
    """
    parent = os.getppid() if parent_pid is None else int(parent_pid)
    ok = _set_pdeathsig(sig)
    if os.getppid() != parent:     # the parent died before prctl took effect
        _end_self(sig)
    if watchdog or (watchdog is None and not ok):
        _watchdog(parent, sig)
    return ok


def worker_initializer(parent_pid: int, initializer: Callable[..., Any] | None = None,
                       initargs: tuple = ()) -> None:
    """Pool worker set-up: :func:`die_with_parent`, default ``SIGTERM``, ignore ``SIGINT`` (the parent handles
    Ctrl-C), then the caller's own ``initializer(*initargs)``."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


def shutdown_pool(pool: ProcessPoolExecutor, grace_s: float = 5.0) -> None:
    """Stop ``pool`` now: cancel pending futures, terminate its workers, kill those still alive after ``grace_s``."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in processes:
        with contextlib.suppress(Exception):
            p.join(grace_s)
            if p.is_alive():
                p.kill()
                p.join(grace_s)


@contextlib.contextmanager
def terminate_on_sigterm(cleanup: Callable[[], None] | None = None) -> Iterator[None]:
    """While inside: ``SIGTERM`` runs ``cleanup()`` and raises :class:`Terminated` in the main thread.

    Outside the main thread (where Python cannot install handlers) nothing is installed.
    The previous handler is restored on exit.  ``cleanup`` runs inside the signal handler:
    keep it to things safe there (``Popen.terminate``); pools are shut down by
    :func:`process_pool` as the exception unwinds, outside any of the pool's locks.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_term(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one stop at a time: cleanup is not interrupted
        if cleanup is not None:
            cleanup()
        raise Terminated(signum)

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def process_pool(workers: int, initializer: Callable[..., Any] | None = None, initargs: tuple = (),
                 mp_context: Any = None) -> Iterator[ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` of ``workers`` processes that end with this process (module docstring).

    A normal exit waits for the submitted work; an exception (``Terminated`` on ``SIGTERM``,
    ``KeyboardInterrupt``, an error in the body) cancels what is pending and terminates the
    workers before it propagates.
    """
    pool = ProcessPoolExecutor(workers, mp_context=mp_context, initializer=worker_initializer,
                               initargs=(os.getpid(), initializer, initargs))
    try:
        with terminate_on_sigterm():
            yield pool
    except BaseException:
        shutdown_pool(pool)
        raise
    pool.shutdown(wait=True)


def pool_map(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int) -> list[Any]:
    """``[fn(job) for job in jobs]``, in a :func:`process_pool` of ``min(workers, len(jobs))`` processes when
    that is more than one (``fn`` and the jobs must then pickle), else in this process."""
    if workers > 1 and len(jobs) > 1:
        with process_pool(min(workers, len(jobs))) as pool:
            return list(pool.map(fn, jobs))
    return [fn(job) for job in jobs]


def _preexec(parent_pid: int) -> Callable[[], None]:
    def preexec() -> None:          # in the forked child, before exec: async-signal-safe work only
        _set_pdeathsig(signal.SIGTERM)
        if os.getppid() != parent_pid:
            os._exit(128 + signal.SIGTERM)
    return preexec


def popen(args: Any, **kwargs: Any) -> subprocess.Popen:
    """``subprocess.Popen(args, **kwargs)`` whose process gets ``SIGTERM`` when this one dies (Linux).

    Use it inside :func:`terminate_on_sigterm` with a cleanup that terminates the process
    to also stop it when this process is asked to stop.
    """
    if _prctl() is not None and "preexec_fn" not in kwargs:
        kwargs["preexec_fn"] = _preexec(os.getpid())
    return subprocess.Popen(args, **kwargs)
