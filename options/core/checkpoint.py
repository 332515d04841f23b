"""The one checkpoint format of Skillworks: a NumPy ``.npz`` of arrays plus JSON metadata.

A checkpoint file holds

* ``__skillworks__`` — a JSON document ``{"format": 1, "kind": str, "version": int, "config": {...}}``
  stored as a uint8 array, and
* any number of named numeric arrays.

Loading uses ``numpy.load(allow_pickle=False)``: object arrays (the only way a
pickle can ride inside an ``.npz``) are refused, so opening a checkpoint never
executes code from the file.  Torch modules are saved as their ``state_dict``
converted to arrays.  Skills, option sets, estimators and learners all save
through :func:`save` and load through :func:`load`; ``skills`` may import this
module (it is the format the shared estimators are saved in).
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import math
import os
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from worlds.validation import check, declare, integer, optional, real

FORMAT = 1
META_KEY = "__skillworks__"

#: Default limits of :func:`load` (a caller can raise them): bytes one array may declare, bytes all
#: arrays together may declare, the largest decompressed/compressed ratio of a compressed member, members.
MAX_BYTES = 256 * 2**20
MAX_TOTAL_BYTES = 512 * 2**20
MAX_RATIO = 100.0
MAX_MEMBERS = 4096
MAX_META_BYTES = 16 * 2**20
#: Default limits of :func:`size` / :func:`check_sizes`: one size in a config, elements a config implies.
MAX_SIZE = 2**20
MAX_ELEMENTS = 2**25
#: Config keys that are sizes of objects a loader builds (checked by :func:`check_sizes`).
SIZE_KEYS = frozenset({"n_states", "n_actions", "n_features", "n_weights", "n_options", "n_basis", "n_dims",
                       "obs_dim", "act_dim", "dim", "n_in", "n_out", "hidden", "n_blocks"})
_NUMERIC_KINDS = "biuf"


class CheckpointError(ValueError):
    """A checkpoint that is corrupted, of another kind, of an unsupported version, or unsafe."""


def save(path: str | os.PathLike, kind: str, version: int, config: dict[str, Any],
         arrays: dict[str, np.ndarray] | None = None) -> Path:
    """Write ``arrays`` and JSON ``config`` to ``path`` (``.npz`` appended if missing); atomic replace."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    arrays = dict(arrays or {})
    if META_KEY in arrays:
        raise CheckpointError(f"array name {META_KEY!r} is reserved")
    meta = json.dumps({"format": FORMAT, "kind": kind, "version": int(version), "config": config}, sort_keys=True)
    payload = {name: np.asarray(a) for name, a in arrays.items()}
    for name, a in payload.items():
        if a.dtype == object:
            raise CheckpointError(f"array {name!r} has dtype object; only numeric arrays can be saved")
    payload[META_KEY] = np.frombuffer(meta.encode("utf-8"), dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **payload)
    os.replace(tmp, path)
    return path


def is_int(value: Any) -> bool:
    """``value`` is an ``int`` and not a ``bool`` (the check of every integer field)."""
    return isinstance(value, int) and not isinstance(value, bool)


def size(config: dict[str, Any], key: str, limit: int = MAX_SIZE, minimum: int = 1) -> int:
    """``config[key]`` as a size: an int (not a bool) in ``[minimum, limit]``; else :class:`CheckpointError`."""
    if not isinstance(config, dict) or key not in config:
        raise CheckpointError(f"config has no {key!r}")
    value = config[key]
    if not is_int(value):
        raise CheckpointError(f"config {key!r} must be an integer, got {type(value).__name__} {value!r:.60}")
    if not minimum <= value <= limit:
        raise CheckpointError(f"config {key!r} = {value} is outside [{minimum}, {limit}]")
    return value


def check_sizes(config: Any, limit: int = MAX_SIZE, max_elements: int = MAX_ELEMENTS, _where: str = "config") -> None:
    """Check every size in ``config`` (keys in :data:`SIZE_KEYS`, at any depth) before anything is built.

    Each size must be an int in ``[0, limit]`` (``hidden``: a list of them), and the elements a
    level of the config implies — the product of its sizes, and the weights between consecutive
    hidden layers — at most ``max_elements``.
    """
    if isinstance(config, list):
        for i, v in enumerate(config[:10000]):
            check_sizes(v, limit, max_elements, f"{_where}[{i}]")
        return
    if not isinstance(config, dict):
        return
    scalars: list[int] = []
    for key, value in config.items():
        if key in SIZE_KEYS:
            if key == "hidden":
                if not isinstance(value, (list, tuple)) or len(value) > 64:
                    raise CheckpointError(f"{_where} 'hidden' must be a list of at most 64 sizes, got {value!r:.60}")
                hidden = [size({"hidden": h}, "hidden", limit, 1) for h in value]
                widest = max(hidden, default=0)
                pairs = sum(a * b for a, b in zip(hidden, hidden[1:]))
                if pairs > max_elements:
                    raise CheckpointError(f"{_where} hidden sizes {hidden} imply {pairs} weights (limit {max_elements})")
                scalars.append(widest)
            elif value is not None:
                scalars.append(size(config, key, limit, 0))
        elif isinstance(value, (dict, list)):
            check_sizes(value, limit, max_elements, f"{_where}.{key}")
    if math.prod(scalars) > max_elements:
        raise CheckpointError(f"{_where} sizes imply {math.prod(scalars)} elements (limit {max_elements})")


def table(arrays: dict[str, np.ndarray], key: str, shape: tuple[int, ...] | None = None,
          kinds: str = "f", dtype: Any = float) -> np.ndarray:
    """``arrays[key]`` checked (present, real numeric of a kind in ``kinds``, of ``shape``) as a copy of ``dtype``."""
    a = arrays.get(key) if isinstance(arrays, dict) else None
    if not isinstance(a, np.ndarray):
        raise CheckpointError(f"array {key!r} missing")
    if a.dtype.kind not in kinds or a.dtype.fields is not None:
        raise CheckpointError(f"array {key!r} has dtype {a.dtype}, expected one of kinds {kinds!r} "
                              f"(b bool, i/u integer, f real float)")
    if shape is not None and tuple(a.shape) != tuple(shape):
        raise CheckpointError(f"array {key!r} is not of shape {tuple(shape)} (has shape {a.shape})")
    return a.astype(dtype)


def set_generator_state(rng: np.random.Generator, state: Any) -> None:
    """Restore a NumPy generator's ``bit_generator.state``; one that does not fit raises :class:`CheckpointError`."""
    bg = rng.bit_generator
    want = type(bg).__name__
    if not (isinstance(state, dict) and state.get("bit_generator") == want and isinstance(state.get("state"), dict)):
        raise CheckpointError(f"generator state is not a {want} state")
    try:
        bg.state = state
    except (ValueError, TypeError, KeyError, OverflowError) as e:
        raise CheckpointError(f"generator state does not fit a {want} ({e})") from None


def _read_members(path: Path, max_bytes: int, max_total_bytes: int, max_ratio: float,
                  max_members: int) -> dict[str, np.ndarray]:
    """Every ``.npy`` member, each header checked (shape, dtype, declared size) before its data is read."""
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path}: not a zip archive, so not a readable checkpoint")
    arrays: dict[str, np.ndarray] = {}
    total = 0
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
        if len(infos) > max_members:
            raise CheckpointError(f"{path}: {len(infos)} members (limit max_members={max_members})")
        for info in infos:
            name = info.filename
            if not name.endswith(".npy"):
                raise CheckpointError(f"{path}: member {name!r} is not a .npy array")
            if info.file_size > max_bytes + 65536:
                raise CheckpointError(f"{path}: member {name!r} declares {info.file_size} bytes "
                                      f"(limit max_bytes={max_bytes})")
            if info.compress_type != zipfile.ZIP_STORED and info.file_size > max_ratio * max(info.compress_size, 1024):
                raise CheckpointError(f"{path}: member {name!r} inflates {info.compress_size} bytes to "
                                      f"{info.file_size} (ratio limit max_ratio={max_ratio})")
            with zf.open(info) as f:
                version = np.lib.format.read_magic(f)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
                elif version == (2, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
                else:
                    raise CheckpointError(f"{path}: member {name!r} has .npy version {version}, reads 1.0 and 2.0")
                if dtype.hasobject:
                    raise CheckpointError(f"{path}: refused to load, member {name!r} carries a pickled object "
                                          f"(dtype {dtype})")
                if dtype.kind not in _NUMERIC_KINDS or dtype.fields is not None or dtype.subdtype is not None:
                    raise CheckpointError(f"{path}: member {name!r} has dtype {dtype}; only real numeric "
                                          f"(bool, integer, float) arrays are read")
                nbytes = math.prod(shape) * dtype.itemsize
                if nbytes > max_bytes:
                    raise CheckpointError(f"{path}: member {name!r} declares shape {shape} of {dtype} = {nbytes} "
                                          f"bytes (limit max_bytes={max_bytes})")
                total += nbytes
                if total > max_total_bytes:
                    raise CheckpointError(f"{path}: arrays declare {total} bytes in all "
                                          f"(limit max_total_bytes={max_total_bytes})")
                if nbytes > info.file_size:
                    raise CheckpointError(f"{path}: member {name!r} declares {nbytes} bytes of data but holds "
                                          f"{info.file_size}")
                data = f.read(nbytes)
                if len(data) != nbytes:
                    raise CheckpointError(f"{path}: member {name!r} is truncated ({len(data)} of {nbytes} bytes)")
                if f.read(1):
                    raise CheckpointError(f"{path}: member {name!r} has data after its array")
            arr = np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C").copy(
                order="F" if fortran else "C")
            arrays[name[:-len(".npy")]] = arr
    return arrays


_LIMITS: contextvars.ContextVar[Mapping[str, float]] = contextvars.ContextVar(
    "checkpoint_limits", default=MappingProxyType({"max_bytes": MAX_BYTES, "max_total_bytes": MAX_TOTAL_BYTES,
                                                   "max_ratio": MAX_RATIO, "max_members": MAX_MEMBERS}))


@contextlib.contextmanager
def limits(**raised: float):
    """Raise the load limits of :func:`load` for every load inside the block — also the loads that
    classes make (``QLearning.load``, ``DMP.load``, …), which take no limit arguments of their own::

        with checkpoint.limits(max_bytes=2**31, max_total_bytes=2**32):
            learner = QLearning.load("big.npz")
    """
    unknown = sorted(set(raised) - set(_LIMITS.get()))
    if unknown:
        raise TypeError(f"unknown checkpoint limit(s) {unknown}; the limits are {sorted(_LIMITS.get())}")
    raised = {name: check(value, LOAD_LIMITS[name], name, "checkpoint.limits") for name, value in raised.items()}
    token = _LIMITS.set(_LIMITS.get() | raised)
    try:
        yield
    finally:
        _LIMITS.reset(token)


LOAD_LIMITS = {"max_bytes": integer(ge=1), "max_total_bytes": integer(ge=1), "max_ratio": real(ge=1),
               "max_members": integer(ge=1)}
"""What each load limit may be: a positive size, and a ratio ≥ 1 (NaN would turn the inflation check off)."""


@declare(**{name: optional(spec) for name, spec in LOAD_LIMITS.items()})
def load(path: str | os.PathLike, kind: str | None = None, versions: tuple[int, ...] | None = None, *,
         max_bytes: int | None = None, max_total_bytes: int | None = None, max_ratio: float | None = None,
         max_members: int | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a checkpoint; return ``(meta, arrays)``.

    Before any array data is read, the zip directory and every ``.npy`` header are checked:
    each array must be real numeric (bool, integer, float; never object, complex, string or
    datetime) and declare at most ``max_bytes`` (all together ``max_total_bytes``); a compressed
    member may not inflate by more than ``max_ratio``; at most ``max_members`` members.  A limit
    left ``None`` is the module default (:data:`MAX_BYTES`, …) or the one :func:`limits` raised.

    Raises :class:`CheckpointError` if the file is not a Skillworks checkpoint, is corrupted,
    carries a pickle, exceeds a limit, is of another ``kind``, or of a version not in ``versions``.
    """
    active = _LIMITS.get()
    max_bytes = active["max_bytes"] if max_bytes is None else max_bytes
    max_total_bytes = active["max_total_bytes"] if max_total_bytes is None else max_total_bytes
    max_ratio = active["max_ratio"] if max_ratio is None else max_ratio
    max_members = active["max_members"] if max_members is None else max_members
    path = Path(path)
    if not path.exists() and path.with_name(path.name + ".npz").exists():
        path = path.with_name(path.name + ".npz")
    if not path.exists():
        raise FileNotFoundError(path)
    try:
        arrays = _read_members(path, max_bytes, max_total_bytes, max_ratio, max_members)
    except CheckpointError:
        raise
    except (ValueError, zipfile.BadZipFile, OSError, EOFError, KeyError, zlib.error, NotImplementedError,
            RuntimeError, OverflowError, TypeError, SyntaxError, UnicodeDecodeError) as e:
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(e).__name__}: {e})") from None
    if META_KEY not in arrays:
        raise CheckpointError(f"{path}: not a Skillworks checkpoint (no {META_KEY} entry)")
    raw = arrays.pop(META_KEY)
    if raw.size > MAX_META_BYTES:
        raise CheckpointError(f"{path}: corrupted metadata ({raw.size} bytes, limit {MAX_META_BYTES})")
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise CheckpointError(f"{path}: corrupted metadata ({META_KEY} must be a 1-d uint8 array, "
                              f"got {raw.dtype} of shape {raw.shape})")
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise CheckpointError(f"{path}: corrupted metadata ({e})") from None
    if not (isinstance(meta, dict) and isinstance(meta.get("kind"), str)
            and is_int(meta.get("version")) and isinstance(meta.get("config"), dict)):
        raise CheckpointError(f"{path}: corrupted metadata (need an object with kind, an integer version "
                              f"and config)")
    if not is_int(meta.get("format")) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: checkpoint format {meta.get('format')!r}, this Skillworks reads {FORMAT}")
    if kind is not None and meta.get("kind") != kind:
        raise CheckpointError(f"{path}: holds a {meta.get('kind')!r}, expected a {kind!r}")
    if versions is not None and meta.get("version") not in versions:
        raise CheckpointError(f"{path}: {meta.get('kind')} version {meta.get('version')!r}, supported {list(versions)}")
    return meta, arrays
