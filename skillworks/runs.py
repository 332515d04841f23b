"""Run folders: the on-disk record of one experiment, and where a run goes by default.

A run folder holds::

    config.json      the configuration (written once; a folder is never reused for another config)
    metrics.csv      one row per ``log(...)`` call, appended and fsync'd row by row
    checkpoints/     checkpoints (``options.core.checkpoint`` format)
    plots/           PNG figures
    events.out.tfevents.*   TensorBoard scalars of the logged rows, when ``tensorboard`` is installed
    log.txt          notes about the run (e.g. that TensorBoard could not be written)

Appending survives SIGKILL: each row is one ``write`` of a complete line
followed by ``flush`` + ``fsync``; a torn last line (a write cut short) has no
trailing newline, and is detected and dropped when the file is opened again,
so a resumed run neither loses a finished row nor duplicates one.

One writer at a time: a :class:`RunFolder` holds an exclusive ``flock`` on the folder itself
(``<folder>/.lock`` where a filesystem cannot lock a directory) from opening to
:meth:`RunFolder.close` (or the end of its process: the OS releases the lock on exit, crash
or ``SIGKILL``); a second one — another process, or another ``RunFolder`` in
this one — is refused at once with :class:`RunFolderLocked`.  Off POSIX (no ``fcntl``) there
is no lock.

Identifier columns (:data:`TEXT_COLUMNS`, e.g. ``variant``) are read back as the strings
that were written — ``"01"``, ``"1e5"`` stay strings — other cells are parsed back to
int/float/bool where they look like one.
"""

from __future__ import annotations

import csv
import dataclasses
import errno
import io
import json
import os
import time
from pathlib import Path
from typing import Any
from collections.abc import Iterable

__all__ = ["RunFolderError", "RunFolderLocked", "CsvLog", "RunFolder", "TEXT_COLUMNS", "GROUP_COLUMNS", "STEP_COLUMNS",
           "TENSORBOARD_MISSING", "tensorboard_scalars", "to_config_dict", "default_run_dir"]

TEXT_COLUMNS = ("variant",)
"""Columns that hold identifiers: never parsed as numbers when rows are read back."""


def default_run_dir(command: str) -> Path:
    """``runs/<command>-<YYYYmmdd-HHMMSS>`` under the current directory: where a run goes without ``--out``."""
    return Path("runs") / f"{command}-{time.strftime('%Y%m%d-%H%M%S')}"


class RunFolderError(ValueError):
    """A run folder or metrics file that cannot be used as asked (other config, mismatched row keys)."""


class RunFolderLocked(RunFolderError):
    """Another writer (process or open :class:`RunFolder`) holds the run folder's lock."""


def _lock(folder: Path) -> int | None:
    """An exclusive, non-blocking ``flock`` on the folder itself: its open fd, or RunFolderLocked.

    The directory is locked (nothing is written into it); where a filesystem refuses to lock
    a directory, the file ``<folder>/.lock`` is locked instead.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        return None
    for path, flags in ((folder, os.O_RDONLY), (folder / ".lock", os.O_RDWR | os.O_CREAT)):
        fd = os.open(path, flags, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return fd
        except OSError as e:
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RunFolderLocked(f"{folder} is in use by another writer (its lock is held, "
                                      "e.g. a run or sweep still going); wait for it to end or use another "
                                      "folder") from None
    return None


def to_config_dict(config: Any) -> dict[str, Any]:
    """A JSON-ready ``dict`` of a dataclass instance or a mapping (tuples become lists)."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        config = dataclasses.asdict(config)
    if not isinstance(config, dict):
        raise TypeError(f"config must be a dataclass instance or a dict, got {type(config).__name__}")
    try:
        return json.loads(json.dumps(config))
    except TypeError as e:
        raise RunFolderError(f"config is not JSON-serialisable: {e}") from None


def _format(value: Any) -> str:
    """Exact text of a value: ``repr`` of floats round-trips bit for bit."""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return repr(float(value))  # np.float64 is a float whose repr is "np.float64(...)"
    if hasattr(value, "item") and getattr(value, "shape", None) == ():  # numpy scalar
        return _format(value.item())
    return str(value)


def _parse(text: str) -> Any:
    """Inverse of :func:`_format`: int, then float, then bool, else the string itself."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        pass
    if text in ("True", "False"):
        return text == "True"
    return text


class CsvLog:
    """An append-only CSV file, one fsync'd line per row; torn last lines are dropped on open.

    The header comes from the first row's keys; every later row must have the same keys.
    """

    def __init__(self, path: str | os.PathLike, fsync: bool = True, text_columns: Iterable[str] = TEXT_COLUMNS):
        self.path = Path(path)
        self.fsync = fsync
        self.text_columns = frozenset(text_columns)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._header: list[str] | None = None
        self._count = 0
        self._repair()

    def _repair(self) -> None:
        """Drop a torn last line (no trailing newline) and read the header and row count."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1
            with open(self.path, "r+b") as f:
                f.truncate(keep)
                f.flush()
                os.fsync(f.fileno())
            data = data[:keep]
        lines = data.decode("utf-8").splitlines()
        if lines:
            self._header = next(csv.reader([lines[0]]))
            self._count = len(lines) - 1

    @property
    def header(self) -> list[str] | None:
        return None if self._header is None else list(self._header)

    def __len__(self) -> int:
        return self._count

    def append(self, row: dict[str, Any]) -> None:
        """Append one row (a complete line, flushed and fsync'd before returning)."""
        self.extend([row])

    def extend(self, rows: list[dict[str, Any]]) -> None:
        """Append several rows with one write and one fsync (all complete lines, or a torn last one)."""
        if not rows:
            return
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        header = self._header
        for row in rows:
            if not row:
                raise RunFolderError(f"{self.path}: cannot log an empty row")
            if header is None:
                header = list(row)
                writer.writerow(header)
            elif set(row) != set(header):
                missing = [k for k in header if k not in row]
                extra = [k for k in row if k not in header]
                raise RunFolderError(
                    f"{self.path}: row keys differ from the header {header}: "
                    f"missing {missing}, unexpected {extra}")
            writer.writerow([_format(row[k]) for k in header])
        with open(self.path, "a", encoding="utf-8", newline="") as f:
            f.write(buf.getvalue())
            f.flush()
            if self.fsync:
                os.fsync(f.fileno())
        self._header = header
        self._count += len(rows)

    def replace(self, rows: list[dict[str, Any]]) -> None:
        """Write the whole table ``rows`` in one go, atomically: afterwards the file is all of it, or
        (killed before the rename) what it was before — never a prefix.  The header is ``rows[0]``'s keys."""
        if not rows:
            raise RunFolderError(f"{self.path}: cannot write an empty table")
        self._header = list(rows[0])
        self.rewrite(rows)

    @staticmethod
    def round_trip(rows: list[dict[str, Any]], text_columns: Iterable[str] = TEXT_COLUMNS) -> list[dict[str, Any]]:
        """``rows`` as :meth:`rows` would read them back once written (to compare a table on disk with one)."""
        text = frozenset(text_columns)
        return [{k: _format(v) if k in text else _parse(_format(v)) for k, v in r.items()} for r in rows]

    def rewrite(self, rows: list[dict[str, Any]]) -> None:
        """Replace the whole file by ``rows`` atomically (temp file, fsync, rename); header kept."""
        header = self._header
        if header is None:
            return
        for r in rows:
            if set(r) != set(header):
                raise RunFolderError(f"{self.path}: row keys {list(r)} differ from the header {header}")
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(header)
        writer.writerows([_format(r[k]) for k in header] for r in rows)
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        self._count = len(rows)

    def rows(self) -> list[dict[str, Any]]:
        """All complete rows, values parsed back to int/float/bool/str (``text_columns`` stay str)."""
        if not self.path.exists():
            return []
        text = self.path.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None)
        if header is None:
            return []
        text_columns = self.text_columns
        return [{k: v if k in text_columns else _parse(v) for k, v in zip(header, line)} for line in reader]

    def done_keys(self, *keys: str) -> set[tuple]:
        """The set of ``tuple(row[k] for k in keys)`` over rows already written (for resuming)."""
        if not keys:
            raise ValueError("done_keys needs at least one key name")
        rows = self.rows()
        if rows and any(k not in rows[0] for k in keys):
            raise RunFolderError(f"{self.path}: no column(s) {[k for k in keys if k not in rows[0]]}; "
                                 f"columns are {list(rows[0])}")
        return {tuple(r[k] for k in keys) for r in rows}


GROUP_COLUMNS = ("goal", "options", "learner", "variant", "estimator", "seed")
"""Identifying columns: with any other text-valued column, they name a row's TensorBoard group."""

STEP_COLUMNS = ("episode", "step")
"""The first of these a row has (an int) is its TensorBoard step."""

TENSORBOARD_MISSING = ("TensorBoard: no events written (the tensorboard package is not importable; "
                       "pip install tensorboard)")
"""The note a run folder records (``log.txt``, once) when it was asked for TensorBoard without the package."""


def _summary_writer() -> Any | None:
    """``torch.utils.tensorboard.SummaryWriter``, or ``None`` when it (or ``tensorboard``) cannot be imported."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # ImportError, or a broken/partial install: never fail a run over the live view
        return None
    return SummaryWriter


def tensorboard_scalars(row: dict[str, Any], index: int) -> tuple[int, dict[str, float]]:
    """The TensorBoard step and ``{tag: value}`` of one metrics row (the rule in :class:`RunFolder`)."""
    group = [f"{k}={_format(v)}" for k, v in row.items() if k in GROUP_COLUMNS or isinstance(v, str)]
    prefix = "/".join(group)
    step_key = next((k for k in STEP_COLUMNS if k in row), None)
    step = index
    if step_key is not None:
        try:
            step = int(row[step_key])
        except (TypeError, ValueError):
            step_key = None  # not a number: an ordinary column, and the row index is the step
    scalars = {}
    for key, value in row.items():
        if key == step_key or key in GROUP_COLUMNS or isinstance(value, str):
            continue
        try:
            number = float(value)
        except (TypeError, ValueError):
            continue
        scalars[f"{prefix}/{key}" if prefix else key] = number
    return step, scalars


class RunFolder:
    """A folder for one run: ``config.json``, incremental ``metrics.csv``, checkpoints, plots.

    ``RunFolder(path, config)`` creates the folder and writes ``config.json``; reopening an
    existing folder with the same config resumes it (rows already logged stay), with a
    different config raises :class:`RunFolderError` — nothing already there is overwritten.
    While open it holds the folder's lock (module docstring): a second writer gets
    :class:`RunFolderLocked` before anything is read or written.

    TensorBoard is the live view, ``metrics.csv`` the record: with ``tensorboard=True`` (the
    default) every row logged through :meth:`log` / :meth:`log_many` is also written as
    scalars through ``torch.utils.tensorboard.SummaryWriter`` into the folder itself
    (``events.out.tfevents.*``; a resumed run adds a new event file next to the old ones).
    Without the ``tensorboard`` package nothing is written and the run goes on; the folder
    says so once, in ``log.txt`` (:data:`TENSORBOARD_MISSING`, also :attr:`tensorboard_note`).
    ``tensorboard=False`` writes none.  Only the process that opened the folder writes
    (worker processes return their rows to it).

    The tag rule, per row:

    * group: the row's identifying columns, in column order — those in :data:`GROUP_COLUMNS`
      (goal, options, learner, variant, estimator, seed) and any other text-valued column —
      as ``name=value`` joined by ``/`` (``goal=G1/options=H/seed=0``);
    * step: the row's ``episode`` column, else its ``step`` column (:data:`STEP_COLUMNS`),
      else the row's index in ``metrics.csv``;
    * one scalar per other column that is a number (bools as 0/1), tagged
      ``<group>/<column>`` (``goal=G1/options=H/seed=0/steps``), or ``<column>`` for a row
      without identifying columns.

    Rows dropped by :meth:`prune_incomplete` and logged again on resume appear twice in
    TensorBoard (at the same steps); the CSV holds them once.
    """

    CONFIG = "config.json"
    METRICS = "metrics.csv"

    LOG = "log.txt"

    def __init__(self, path: str | os.PathLike, config: Any, *, tensorboard: bool = True):
        self.path = Path(path)
        self.config = to_config_dict(config)
        self._tb = None
        self.tensorboard_note: str | None = None
        """Why no TensorBoard events are written although they were asked for (else ``None``)."""
        self._lock_fd: int | None = None
        self.path.mkdir(parents=True, exist_ok=True)
        self._lock_fd = _lock(self.path)
        try:
            self._open(tensorboard)
        except BaseException:
            self.close()
            raise

    @property
    def tensorboard(self) -> bool:
        """Whether rows logged now also go to TensorBoard."""
        return self._tb is not None

    def note(self, line: str) -> None:
        """Append ``line`` to the folder's ``log.txt`` unless it is already there (said once per folder)."""
        path = self.path / self.LOG
        if path.exists() and line in path.read_text(encoding="utf-8").splitlines():
            return
        with open(path, "a", encoding="utf-8") as f:
            f.write(line + "\n")

    def _open(self, tensorboard: bool) -> None:
        config_path = self.path / self.CONFIG
        if config_path.exists():
            try:
                existing = json.loads(config_path.read_text(encoding="utf-8"))
            except json.JSONDecodeError as e:
                raise RunFolderError(f"{config_path}: unreadable config ({e}); refusing to reuse the folder") from None
            if existing != self.config:
                diff = sorted(k for k in set(existing) | set(self.config) if existing.get(k) != self.config.get(k))
                raise RunFolderError(
                    f"{self.path} already holds a run with a different config (differs in {diff}); "
                    "use another folder")
        else:
            tmp = config_path.with_name(self.CONFIG + ".tmp")
            tmp.write_text(json.dumps(self.config, indent=2) + "\n", encoding="utf-8")
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
            os.replace(tmp, config_path)
        self.metrics = CsvLog(self.path / self.METRICS)
        if tensorboard:
            writer = _summary_writer()
            if writer is None:
                self.tensorboard_note = TENSORBOARD_MISSING
                self.note(TENSORBOARD_MISSING)
            else:
                self._tb = writer(log_dir=str(self.path))

    def _to_tensorboard(self, rows: list[dict[str, Any]], start: int) -> None:
        if self._tb is None:
            return
        for i, row in enumerate(rows):
            step, scalars = tensorboard_scalars(row, start + i)
            for tag, value in scalars.items():
                self._tb.add_scalar(tag, value, global_step=step)
        self._tb.flush()

    def log(self, **row: Any) -> None:
        """Append one row to ``metrics.csv`` (fsync'd) and, if enabled, to TensorBoard."""
        self.metrics.append(row)
        self._to_tensorboard([row], len(self.metrics) - 1)

    def log_many(self, rows: list[dict[str, Any]]) -> None:
        """Append many rows with one fsync (e.g. a whole run's episodes), and to TensorBoard."""
        start = len(self.metrics)
        self.metrics.extend(rows)
        self._to_tensorboard(rows, start)

    def rows(self) -> list[dict[str, Any]]:
        """Every complete row of ``metrics.csv``."""
        return self.metrics.rows()

    def prune_incomplete(self, keys: Iterable[str], count: int) -> set[tuple]:
        """Drop rows of groups (same values of ``keys``) with fewer than ``count`` rows; return the complete groups.

        For resuming work logged in batches (:meth:`log_many`, one batch per group, e.g. per
        seed): a kill mid-batch can leave a prefix of it, and pruning that prefix before
        re-running the group keeps every row exactly once. The file is rewritten
        (atomically) only when something is dropped.
        """
        keys = tuple(keys)
        rows = self.rows()
        sizes: dict[tuple, int] = {}
        for r in rows:
            key = tuple(r[k] for k in keys)
            sizes[key] = sizes.get(key, 0) + 1
        complete = {k for k, n in sizes.items() if n >= count}
        if len(complete) != len(sizes):
            self.metrics.rewrite([r for r in rows if tuple(r[k] for k in keys) in complete])
        return complete

    def done_keys(self, *keys: str) -> set[tuple]:
        """``{tuple(row[k] for k in keys)}`` of logged rows: what a resumed run can skip."""
        return self.metrics.done_keys(*keys)

    @property
    def checkpoint_dir(self) -> Path:
        """``<run>/checkpoints`` (created on first use)."""
        path = self.path / "checkpoints"
        path.mkdir(exist_ok=True)
        return path

    def plot_path(self, name: str) -> Path:
        """``<run>/plots/<name>`` (``.png`` added when ``name`` has no suffix)."""
        path = self.path / "plots"
        path.mkdir(exist_ok=True)
        return path / (name if Path(name).suffix else f"{name}.png")

    def close(self) -> None:
        """Flush TensorBoard and release the folder's lock (idempotent)."""
        if self._tb is not None:
            self._tb.close()
            self._tb = None
        fd, self._lock_fd = getattr(self, "_lock_fd", None), None
        if fd is not None:
            os.close(fd)  # releases the flock (unless a forked child still shares the descriptor)

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r}, rows={len(self.metrics)})"
