"""Sweep runner: a declarative grid of variants × seeds over any example's dataclass config.

An *example* is a module exposing ``run(config, run_dir) -> dict`` whose ``config`` is a
dataclass (found as the annotation of ``run``'s first parameter, else the module's
``CONFIG`` attribute, else its single ``*Config`` dataclass). A sweep file (JSON or TOML)
names the example, base overrides, the variants and the seeds::

    example = "hallway"            # examples.hallway; or "package.module[:function]"
    seeds = 10                     # range(10); or an explicit list [0, 1, 7]
    seed_field = "seed"            # config field that receives the seed (default "seed")
    retries = 2                    # extra attempts for a run that raises (default 2)

    [base]                         # overrides applied to every variant
    episodes = 100

    [variants.primitives]          # one table per variant: field overrides
    option_set = "primitives"
    [variants.options]
    option_set = "hallway"

Every key is checked against the config dataclass (unknown field, wrong type, and the
dataclass's own ``__post_init__`` checks) before anything runs.

The sweep folder::

    sweep.json                     the validated spec (a folder is never reused for another spec)
    results.csv                    one row per finished (variant, seed): scalars returned by run()
    failures.csv                   one row per failed attempt (variant, seed, attempt, error)
    failures/<variant>-seed<s>-attempt<k>.txt   the traceback
    runs/<variant>/seed_<s>/       the run folder given to run(), plus result.json
    plots/<curve>.png, summary.md  written at the end, or on demand (``--summarize``)

``run()``'s scalar entries become columns of ``results.csv``; 1-D numeric sequences are
curves, plotted per variant as the mean with a 95% band over seeds.

Backends: ``local`` (default) keeps ``workers`` forked processes, each fed one run at a time,
so a worker that dies is charged to the run it was running and replaced; ``ray`` submits each
run as a one-CPU Ray task, against ``ray.init()`` on this machine or an existing cluster
(``--ray-address``). Workers that do not see the sweep folder (no shared filesystem) run in a
temporary folder and ship its files back. Same seeds give the same numbers on both.

Resuming is exact: a run executes in ``seed_<s>.partial-<id>``, is renamed to ``seed_<s>``
once ``result.json`` is written, and only then gets its row; a re-started sweep drops
partial folders, adopts finished folders that lack a row, and runs what is missing — so a
SIGTERM/SIGKILL of the runner neither loses nor duplicates a row.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import json
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import time
import traceback
import types
import typing
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from examples.runs import CsvLog, RunFolder, RunFolderError

__all__ = ["SweepConfigError", "SweepSpec", "Sweep", "load_spec", "resolve_example", "summarize", "main"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_SPEC_KEYS = {"example", "seeds", "variants", "base", "seed_field", "retries", "name"}


class SweepConfigError(ValueError):
    """A sweep file or variant that cannot run: unknown key, wrong type, bad seeds, unknown example."""


# --------------------------------------------------------------------------- examples

def resolve_example(name: str) -> tuple[Callable[..., dict], type]:
    """``(run, ConfigClass)`` of an example: ``"hallway"`` → ``examples.hallway``; ``"pkg.mod[:fn]"``."""
    module_name, _, func_name = name.partition(":")
    candidates = [module_name] if "." in module_name else [f"examples.{module_name}", module_name]
    module = None
    for candidate in candidates:
        try:
            module = importlib.import_module(candidate)
            break
        except ModuleNotFoundError as e:
            if e.name != candidate and not candidate.startswith(f"{e.name}."):
                raise
    if module is None:
        raise SweepConfigError(f"unknown example {name!r}: no module {' or '.join(candidates)}")
    func_name = func_name or "run"
    run = getattr(module, func_name, None)
    if not callable(run):
        raise SweepConfigError(f"example {name!r}: module {module.__name__} has no function {func_name}()")
    config_cls = _config_class(module, run)
    if config_cls is None:
        raise SweepConfigError(f"example {name!r}: cannot find its config dataclass (annotate the first "
                               f"parameter of {func_name}() or set CONFIG in {module.__name__})")
    return run, config_cls


def _config_class(module: types.ModuleType, run: Callable) -> type | None:
    try:
        hints = typing.get_type_hints(run)
    except Exception:  # unresolvable annotations: fall back to the module's attributes
        hints = {}
    params = list(inspect.signature(run).parameters.values())
    if params and dataclasses.is_dataclass(hints.get(params[0].name)):
        return hints[params[0].name]
    annotation = params[0].annotation if params else None
    if isinstance(annotation, str):
        annotation = annotation.strip("'\"")
    if isinstance(annotation, str) and "." in annotation:  # "package.module.Class": imported only now
        module_name, _, cls_name = annotation.rpartition(".")
        try:
            cls = getattr(importlib.import_module(module_name), cls_name, None)
        except ImportError as e:
            raise SweepConfigError(f"{run.__module__}.{run.__name__}: cannot import its config {annotation} "
                                   f"({e})") from None
        if dataclasses.is_dataclass(cls):
            return cls
    config = getattr(module, "CONFIG", None)
    if dataclasses.is_dataclass(config):
        return config if isinstance(config, type) else type(config)
    found = [obj for key, obj in vars(module).items()
             if key.endswith("Config") and isinstance(obj, type) and dataclasses.is_dataclass(obj)
             and obj.__module__ == module.__name__]
    return found[0] if len(found) == 1 else None


# --------------------------------------------------------------------------- validation

def _coerce(value: Any, tp: Any, where: str) -> Any:
    """``value`` converted to annotation ``tp`` (list → tuple, int → float) or SweepConfigError."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any or tp is object:
        return value
    if origin in (typing.Union, types.UnionType):
        errors = []
        for option in args:
            try:
                return _coerce(value, option, where)
            except SweepConfigError as e:
                errors.append(str(e))
        raise SweepConfigError(f"{where}: {value!r} matches none of {_type_name(tp)}")
    if tp is type(None):
        if value is None:
            return None
        raise SweepConfigError(f"{where}: expected None, got {value!r}")
    if origin is typing.Literal:
        if value in args and not (isinstance(value, bool) != any(isinstance(a, bool) for a in args if a == value)):
            return value
        raise SweepConfigError(f"{where}: {value!r} is not one of {list(args)}")
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise SweepConfigError(f"{where}: expected a bool, got {type(value).__name__} {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise SweepConfigError(f"{where}: expected an int, got {type(value).__name__} {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise SweepConfigError(f"{where}: expected a float, got {type(value).__name__} {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise SweepConfigError(f"{where}: expected a str, got {type(value).__name__} {value!r}")
    if origin in (tuple, list) or tp in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise SweepConfigError(f"{where}: expected a {_type_name(tp)}, got {type(value).__name__} {value!r}")
        container = origin or tp
        if not args:
            return container(value)
        if container is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(args) != len(value):
                raise SweepConfigError(f"{where}: expected {len(args)} items ({_type_name(tp)}), got {len(value)}")
            return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        return container(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise SweepConfigError(f"{where}: expected a table/dict, got {type(value).__name__} {value!r}")
        if len(args) == 2:
            return {_coerce(k, args[0], f"{where} key"): _coerce(v, args[1], f"{where}[{k!r}]")
                    for k, v in value.items()}
        return dict(value)
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise SweepConfigError(f"{where}: expected {tp.__name__}, got {type(value).__name__} {value!r}")
    return value  # an annotation we cannot check (TypeVar, callable protocols): pass through


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) if isinstance(tp, type) else str(tp).replace("typing.", "")


def _init_fields(config: Any) -> dict[str, Any]:
    return {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.init}


def build_config(config_cls: type, overrides: dict[str, Any], where: str) -> Any:
    """A ``config_cls`` instance with ``overrides`` checked (names, types) and applied."""
    fields = {f.name: f for f in dataclasses.fields(config_cls) if f.init}
    try:
        hints = typing.get_type_hints(config_cls)
    except Exception:
        hints = {}
    values = {}
    for key, value in overrides.items():
        if key not in fields:
            import difflib

            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SweepConfigError(f"{where}: unknown key {key!r} for {config_cls.__name__}{hint}; "
                                   f"fields are {sorted(fields)}")
        values[key] = _coerce(value, hints.get(key, Any), f"{where}.{key}")
    try:
        return config_cls(**values)
    except (TypeError, ValueError) as e:
        raise SweepConfigError(f"{where}: {config_cls.__name__} rejects these values: {e}") from None


@dataclass
class SweepSpec:
    """A validated sweep: example name, base overrides, variants (name → overrides), seeds."""

    example: str
    variants: dict[str, dict[str, Any]]
    seeds: list[int]
    base: dict[str, Any] = field(default_factory=dict)
    seed_field: str = "seed"
    retries: int = 2
    name: str | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "sweep") -> "SweepSpec":
        """Check the shape of a parsed sweep file (keys, seeds, variant names)."""
        if not isinstance(data, dict):
            raise SweepConfigError(f"{source}: a sweep is a table/object, got {type(data).__name__}")
        unknown = sorted(set(data) - _SPEC_KEYS)
        if unknown:
            raise SweepConfigError(f"{source}: unknown key(s) {unknown}; a sweep has {sorted(_SPEC_KEYS)}")
        for key in ("example", "variants", "seeds"):
            if key not in data:
                raise SweepConfigError(f"{source}: missing {key!r}")
        if not isinstance(data["example"], str) or not data["example"]:
            raise SweepConfigError(f"{source}: 'example' must be a module name string")
        seeds = data["seeds"]
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            if seeds < 1:
                raise SweepConfigError(f"{source}: 'seeds' = {seeds}; need at least one seed")
            seeds = list(range(seeds))
        if (not isinstance(seeds, list) or not seeds
                or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)):
            raise SweepConfigError(f"{source}: 'seeds' must be a positive int or a non-empty list of ints, "
                                   f"got {data['seeds']!r}")
        if len(set(seeds)) != len(seeds):
            raise SweepConfigError(f"{source}: 'seeds' lists a seed twice: {seeds}")
        variants = data["variants"]
        if not isinstance(variants, dict) or not variants:
            raise SweepConfigError(f"{source}: 'variants' must be a non-empty table of name → overrides")
        for vname, overrides in variants.items():
            if not _NAME.match(vname):
                raise SweepConfigError(f"{source}: variant name {vname!r} must match {_NAME.pattern} "
                                       "(it names a folder)")
            if not isinstance(overrides, dict):
                raise SweepConfigError(f"{source}: variant {vname!r} must be a table of overrides, "
                                       f"got {type(overrides).__name__}")
        base = data.get("base", {})
        if not isinstance(base, dict):
            raise SweepConfigError(f"{source}: 'base' must be a table of overrides")
        retries = data.get("retries", 2)
        if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
            raise SweepConfigError(f"{source}: 'retries' must be an int ≥ 0, got {retries!r}")
        seed_field = data.get("seed_field", "seed")
        if not isinstance(seed_field, str):
            raise SweepConfigError(f"{source}: 'seed_field' must be a string")
        name = data.get("name")
        if name is not None and (not isinstance(name, str) or not _NAME.match(name)):
            raise SweepConfigError(f"{source}: 'name' must match {_NAME.pattern}, got {name!r}")
        return cls(example=data["example"], variants={k: dict(v) for k, v in variants.items()},
                   seeds=list(seeds), base=dict(base), seed_field=seed_field, retries=retries, name=name)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def configs(self) -> dict[tuple[str, int], Any]:
        """Every (variant, seed) config, validated against the example's dataclass (runs nothing)."""
        _, config_cls = resolve_example(self.example)
        names = {f.name for f in dataclasses.fields(config_cls)}
        if self.seed_field not in names:
            raise SweepConfigError(f"example {self.example!r}: {config_cls.__name__} has no seed field "
                                   f"{self.seed_field!r}; set 'seed_field'")
        out = {}
        for vname, overrides in self.variants.items():
            if self.seed_field in overrides or self.seed_field in self.base:
                raise SweepConfigError(f"variant {vname!r}: {self.seed_field!r} is set by 'seeds', not by overrides")
            merged = {**self.base, **overrides}
            build_config(config_cls, merged, f"variants.{vname}")
            for seed in self.seeds:
                out[(vname, seed)] = build_config(config_cls, {**merged, self.seed_field: seed},
                                                  f"variants.{vname}")
        return out


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Parse a ``.toml`` or ``.json`` sweep file into a :class:`SweepSpec` (shape checked)."""
    path = Path(path)
    if not path.exists():
        raise SweepConfigError(f"no sweep file {path}")
    text = path.read_text(encoding="utf-8")
    try:
        if path.suffix == ".toml":
            import tomllib

            data = tomllib.loads(text)
        elif path.suffix == ".json":
            data = json.loads(text)
        else:
            raise SweepConfigError(f"{path}: a sweep file is .toml or .json")
    except (ValueError, TypeError) as e:
        if isinstance(e, SweepConfigError):
            raise
        raise SweepConfigError(f"{path}: cannot parse: {e}") from None
    return SweepSpec.from_dict(data, source=str(path))


# --------------------------------------------------------------------------- workers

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


def _worker_init() -> None:
    """Worker set-up: die with the runner (Linux), one thread per library."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@dataclass(frozen=True)
class _Task:
    example: str
    variant: str
    seed: int
    fields: dict[str, Any]
    sweep_dir: str
    sweep_id: str
    attempt: int


def _execute(task: _Task) -> dict[str, Any]:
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
        kwargs = {"progress": False} if "progress" in inspect.signature(run).parameters else {}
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
        return {"ok": False, "variant": task.variant, "seed": task.seed, "attempt": task.attempt,
                "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}


def _same_sweep(sweep_dir: Path, sweep_id: str) -> bool:
    try:
        return json.loads((sweep_dir / "sweep_id").read_text()).get("id") == sweep_id
    except (OSError, ValueError):
        return False


# --------------------------------------------------------------------------- backends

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
        from tensorboard.summary.writer import event_file_writer  # noqa: F401
    except ImportError:
        pass


def _worker_loop(conn) -> None:
    """Body of a local worker process: run the tasks sent down its pipe until the pipe closes."""
    _worker_init()
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:                   # the runner is done with this worker
            return
        conn.send(_execute(task))


class _LocalBackend:
    """``workers`` long-lived processes (forked on Linux), each fed one run at a time through its own pipe.

    Each worker runs one task at a time, so a worker that dies (segfault, ``os._exit``, out
    of memory) identifies exactly the run that killed it: that run alone is charged a
    failed attempt and the worker is replaced. Workers die with the runner
    (``PR_SET_PDEATHSIG`` on Linux).
    """

    def __init__(self, workers: int):
        import multiprocessing as mp
        from multiprocessing.connection import wait

        _preimport()
        self._ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        self._wait = wait
        self._queue: list[_Task] = []
        self._idle: list[tuple[Any, Any]] = [self._spawn() for _ in range(workers)]
        self._busy: dict[Any, tuple[Any, _Task, float]] = {}   # pipe end → (process, task, sent at)

    def _spawn(self) -> tuple[Any, Any]:
        ours, theirs = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=_worker_loop, args=(theirs,), daemon=True, name="sweep-worker")
        process.start()
        theirs.close()                     # the worker holds the only other end: EOF when it dies
        return process, ours

    def submit(self, task: _Task) -> None:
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
        for conn in self._wait(list(self._busy)):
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
                reply = {"ok": False, "variant": task.variant, "seed": task.seed, "attempt": task.attempt,
                         "error": f"worker process died ({why}) without a result", "traceback": ""}
                self._idle.append(self._spawn())
            else:
                if reply["ok"]:            # overhead: from sending the task to its reply, less the run
                    record = reply["record"]
                    record["overhead_seconds"] = time.perf_counter() - sent - record["seconds"]
                self._idle.append((process, conn))
            out.append(reply)
        self._fill()
        return out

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


class _RayBackend:
    """Ray tasks (one CPU each) against ``ray.init()`` locally or an existing cluster ``address``."""

    def __init__(self, workers: int | None, address: str | None):
        try:
            import ray
        except ImportError:
            raise SweepConfigError("--backend ray needs Ray: pip install 'skillworks[ray]'") from None
        self._ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            root = str(Path(__file__).resolve().parent.parent)
            path = os.pathsep.join([root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
            kwargs: dict[str, Any] = {"runtime_env": {"env_vars": {"PYTHONPATH": path}}}
            if address:
                kwargs["address"] = address
            elif workers:
                kwargs["num_cpus"] = workers
            ray.init(log_to_driver=False, configure_logging=False, **kwargs)
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_execute)
        self._refs: dict[Any, _Task] = {}

    def submit(self, task: _Task) -> None:
        self._refs[self._remote.remote(task)] = task

    def wait(self) -> list[dict[str, Any]]:
        done, _ = self._ray.wait(list(self._refs), num_returns=1)
        out = []
        for ref in done:
            task = self._refs.pop(ref)
            try:
                out.append(self._ray.get(ref))
            except Exception as e:  # worker crashed or node lost
                out.append({"ok": False, "variant": task.variant, "seed": task.seed, "attempt": task.attempt,
                            "error": f"ray task failed: {type(e).__name__}: {e}", "traceback": ""})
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


# --------------------------------------------------------------------------- the sweep

class _Interrupted(Exception):
    pass


class Sweep:
    """Run a :class:`SweepSpec` into ``out``; resumable, retrying, local or Ray."""

    def __init__(self, spec: SweepSpec, out: str | os.PathLike, backend: str = "local",
                 workers: int | None = None, ray_address: str | None = None, progress: bool = True):
        if backend not in ("local", "ray"):
            raise SweepConfigError(f"unknown backend {backend!r}; choose 'local' or 'ray'")
        self.spec, self.out = spec, Path(out)
        self.backend, self.ray_address, self.progress = backend, ray_address, progress
        self.workers = workers or max(1, min(os.cpu_count() or 1, len(spec.seeds) * len(spec.variants)))
        self.configs = spec.configs()  # every check happens here, before anything runs or is written

    def run(self) -> dict[str, Any]:
        """Run what is missing; write plots and summary.md.

        Returns ``finished``/``total`` counts, ``failed`` keys with their ``errors``, the
        ``summary`` Markdown, and ``timings``: ``(run seconds, runner overhead seconds)`` per
        run executed now (overhead = the worker's time outside ``run()`` plus the runner's
        handling of the result).
        """
        folder = RunFolder(self.out, self.spec.to_dict(), tensorboard=False)  # refuses another spec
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
        summary = summarize(self.out)
        folder.close()
        return {"finished": len(done), "total": len(self.configs), "failed": sorted(failed),
                "errors": failed, "summary": summary, "timings": overhead}

    def _loop(self, todo, results, failures, previous, failed, done, overhead) -> None:
        backend = (_LocalBackend(self.workers) if self.backend == "local"
                   else _RayBackend(self.workers, self.ray_address))
        attempts_left = {key: self.spec.retries + 1 for key in todo}
        sweep_id = self._sweep_id
        queue = list(todo)

        def submit(key):
            previous[key] = previous.get(key, 0) + 1
            backend.submit(_Task(self.spec.example, key[0], key[1], _init_fields(self.configs[key]),
                                 str(self.out.resolve()), sweep_id, previous[key]))

        def on_term(signum, frame):
            raise _Interrupted(signum)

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
        except (KeyboardInterrupt, _Interrupted):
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


# --------------------------------------------------------------------------- summaries

def summarize(out: str | os.PathLike) -> str:
    """Write ``plots/<curve>.png`` and ``summary.md`` from what a (possibly partial) sweep holds."""
    from examples.plots import plot_curves, summary_table

    out = Path(out)
    spec_path = out / RunFolder.CONFIG
    if not spec_path.exists():
        raise SweepConfigError(f"{out} is not a sweep folder (no {RunFolder.CONFIG})")
    spec = SweepSpec.from_dict(json.loads(spec_path.read_text(encoding="utf-8")), source=str(spec_path))
    rows = CsvLog(out / "results.csv").rows()
    for r in rows:
        r["variant"] = str(r["variant"])
    total = len(spec.variants) * len(spec.seeds)
    failures = CsvLog(out / "failures.csv").rows()
    lines = [f"# Sweep `{spec.name or out.name}` — example `{spec.example}`", "",
             f"{len(rows)} of {total} runs finished ({len(spec.variants)} variants × {len(spec.seeds)} seeds)"
             + (f"; {len(failures)} failed attempt(s), see failures.csv" if failures else "") + ".", ""]
    if rows:
        columns = [k for k in rows[0] if k not in ("variant", "seed", "attempts", "seconds")
                   and all(isinstance(r[k], (int, float)) and not isinstance(r[k], bool) for r in rows)]
        columns.append("seconds")  # the run time, last
        for column in columns:
            finals = {v: np.array([r[column] for r in rows if r["variant"] == v], dtype=float)
                      for v in spec.variants if any(r["variant"] == v for r in rows)}
            lines += [f"## {column}", "", summary_table(finals, metric=column)]
    curves: dict[str, dict[str, list]] = {}
    for vname in spec.variants:
        for seed in spec.seeds:
            path = out / "runs" / vname / f"seed_{seed}" / "result.json"
            if path.exists():
                for cname, values in json.loads(path.read_text(encoding="utf-8"))["curves"].items():
                    curves.setdefault(cname, {}).setdefault(vname, []).append(values)
    if curves:
        lines += ["## Curves", ""]
    for cname, by_variant in curves.items():
        arrays = {}
        for vname, runs in by_variant.items():
            length = min(len(r) for r in runs)
            if length:
                arrays[vname] = np.array([r[:length] for r in runs], dtype=float)
        if not arrays:
            continue
        positive = all(np.all(a > 0) for a in arrays.values())
        logy = positive and max(a.max() for a in arrays.values()) / min(a.min() for a in arrays.values()) > 100
        path = plot_curves(arrays, out / "plots" / f"{cname}.png", ylabel=cname,
                           title=f"{spec.name or out.name}: {cname} (mean, 95% CI)", logy=logy)
        lines += [f"![{cname}]({path.relative_to(out).as_posix()})", ""]
    text = "\n".join(lines)
    tmp = out / "summary.md.tmp"
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, out / "summary.md")
    return text


# --------------------------------------------------------------------------- CLI

_EPILOG = """\
A sweep file (TOML or JSON) names the example, base overrides, variants and seeds:

  example = "examples.ablations:hallway"   # or "hallway", or "package.module:function"
  seeds = 10                               # range(10), or a list [0, 3, 7]
  [base]
  episodes = 200
  [variants.A]
  option_sets = ["A"]
  [variants.H]
  option_sets = ["H"]

Every key is checked against the example's config dataclass before anything runs.
Re-running the same command resumes an interrupted sweep; results.csv, plots/ and
summary.md are in the sweep folder. Format reference: examples/sweep.py.
"""


def build_parser(prog: str = "skillworks ablate", config_help: str = "sweep file (.toml or .json)",
                 config_optional: bool = False) -> argparse.ArgumentParser:
    """The sweep command line (shared by ``python -m examples.sweep`` and ``skillworks ablate``)."""
    parser = argparse.ArgumentParser(
        prog=prog, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_EPILOG,
        description="Run a sweep (variants × seeds) of an example: resumable, on local processes\n"
                    "(default) or on Ray; writes results.csv, plots with 95% bands and summary.md.")
    parser.add_argument("config", metavar="SUITE|FILE" if config_optional else "FILE",
                        nargs="?" if config_optional else None, help=config_help)
    parser.add_argument("--out", help="sweep folder (default runs/<name or file stem>)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local processes (default) or Ray tasks")
    parser.add_argument("--workers", type=int, help="parallel runs (default: CPU count)")
    parser.add_argument("--ray-address", help="existing Ray cluster, e.g. auto or ray://head:10001 "
                                              "(default: start Ray on this machine)")
    parser.add_argument("--summarize", action="store_true",
                        help="only write plots and summary.md from what the folder holds (partial sweeps too)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def run_spec(spec: SweepSpec, args: argparse.Namespace, default_name: str) -> int:
    """Run (or with ``--summarize`` only summarise) ``spec`` as the parsed ``args`` say."""
    out = Path(args.out) if args.out else Path("runs") / (spec.name or default_name)
    if args.summarize:
        print(summarize(out))
        return 0
    if args.workers is not None and args.workers < 1:
        raise SweepConfigError(f"--workers must be ≥ 1, got {args.workers}")
    sweep = Sweep(spec, out, backend=args.backend, workers=args.workers, ray_address=args.ray_address,
                  progress=not args.no_progress)
    try:
        report = sweep.run()
    except (KeyboardInterrupt, _Interrupted):
        print(f"\n[sweep] interrupted; re-run the same command to resume ({out})", file=sys.stderr)
        return 130
    print(report["summary"])
    print(f"[sweep] {report['finished']}/{report['total']} runs in {out}")
    for key in report["failed"]:
        print(f"[sweep] FAILED {key[0]} seed {key[1]}: {report['errors'][key]}", file=sys.stderr)
    return 1 if report["failed"] else 0


def main(argv: list[str] | None = None) -> int:
    """``python -m examples.sweep CONFIG [--out DIR] [--backend ray] [--summarize]``."""
    args = build_parser(prog="python -m examples.sweep").parse_args(argv)
    try:
        spec = load_spec(args.config)
        return run_spec(spec, args, Path(args.config).stem)
    except (SweepConfigError, RunFolderError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
