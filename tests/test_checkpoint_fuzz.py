"""Hostile checkpoint files: ``load`` returns an object or raises ``CheckpointError`` — nothing else.

Property tests flip and truncate real checkpoints of several kinds (a tabular learner, a DMP, a
torch MLP policy, a value estimator), craft ``.npz`` files whose ``.npy`` headers declare random
shapes and dtypes, and tamper with configs (dropped keys, wrong types, huge sizes).  Explicit tests
reproduce each reported attack: a header declaring 10¹¹ float64, a deflate bomb, ``version: true``,
a non-zip file, a complex table, a foreign generator state.
"""

from __future__ import annotations

import atexit
import io
import json
import shutil
import tempfile
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, strategies as st

from options.core import checkpoint
from options.core.checkpoint import CheckpointError
from options.learners import QLearning
from options.core.representations import Tabular
from options.core.values import TD0, load_estimator
from skills.dmp import DMP
from skills.policies import MLPPolicy

# ---------------------------------------------------------------------- real checkpoints
_DIR = Path(tempfile.mkdtemp(prefix="skillworks-fuzz-"))
atexit.register(shutil.rmtree, _DIR, ignore_errors=True)


def _real() -> dict[str, tuple[bytes, object]]:
    q = QLearning(n_states=6, n_actions=3, seed=0)
    q.q[:] = np.arange(18.0).reshape(6, 3)
    dmp = DMP(n_dims=2, n_basis=10)
    mlp = MLPPolicy(obs_dim=3, n_actions=2, hidden=[8], seed=0)
    est = TD0(Tabular(5), alpha=0.1)
    out = {}
    for name, obj, loader in (("q", q, QLearning.load), ("dmp", dmp, DMP.load), ("mlp", mlp, MLPPolicy.load),
                              ("est", est, load_estimator)):
        path = obj.save(_DIR / name)
        out[name] = (path.read_bytes(), loader)
    return out


REAL = _real()
LOADERS = {name: loader for name, (_, loader) in REAL.items()}


def _outcome(data: bytes, loader) -> object:
    """Load ``data`` with ``loader``: the object, or the CheckpointError (any other exception fails the test)."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "c.npz"
        path.write_bytes(data)
        try:
            return loader(path)
        except CheckpointError as e:
            assert str(e), "a CheckpointError must say what is wrong"
            return e


def test_real_checkpoints_load():
    for data, loader in REAL.values():
        assert not isinstance(_outcome(data, loader), CheckpointError)


# ---------------------------------------------------------------------- byte flips and truncations
@given(name=st.sampled_from(sorted(REAL)),
       flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=6))
def test_byte_flips_load_or_raise_checkpoint_error(name, flips):
    data, loader = REAL[name]
    buf = bytearray(data)
    for where, value in flips:
        buf[int(where * len(buf))] = value
    _outcome(bytes(buf), loader)


@given(name=st.sampled_from(sorted(REAL)), keep=st.floats(0, 1, exclude_max=True))
def test_truncations_raise_checkpoint_error(name, keep):
    data, loader = REAL[name]
    assert isinstance(_outcome(data[:int(keep * len(data))], loader), CheckpointError)


# ---------------------------------------------------------------------- crafted .npy headers
def _meta_bytes(kind: str, version: int, config: dict) -> bytes:
    return np.frombuffer(json.dumps({"format": 1, "kind": kind, "version": version, "config": config}).encode(),
                         dtype=np.uint8)


def _npy(descr: str, shape: tuple, payload: bytes = b"", version=(1, 0), fortran: bool = False) -> bytes:
    f = io.BytesIO()
    header = {"descr": descr, "fortran_order": fortran, "shape": shape}
    if version == (1, 0):
        np.lib.format.write_array_header_1_0(f, header)
    else:
        np.lib.format.write_array_header_2_0(f, header)
    return f.getvalue() + payload


def _npz(members: dict[str, bytes], compression=zipfile.ZIP_STORED) -> bytes:
    f = io.BytesIO()
    with zipfile.ZipFile(f, "w", compression=compression) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return f.getvalue()


def _meta_member(kind="learner.tabular_q", version=2, config=None) -> bytes:
    buf = io.BytesIO()
    np.save(buf, _meta_bytes(kind, version, config or {}))
    return buf.getvalue()


def _q_config() -> dict:
    meta, _ = checkpoint.load(_DIR / "q.npz")
    return meta["config"]


DESCRS = ["<f8", ">f8", "<f4", "<i8", "|u1", "|b1", "<c16", "<U4", "|S3", "<M8[s]", "<m8[s]", "|O", "|V8",
          "<f2", "<i2"]
SHAPES = st.lists(st.one_of(st.integers(0, 8), st.sampled_from([3, 6, 10**6, 10**9, 10**11, 2**40]),
                            st.integers(0, 10**12)), min_size=0, max_size=3).map(tuple)


@given(descr=st.sampled_from(DESCRS), shape=SHAPES, extra=st.integers(-16, 16), version=st.sampled_from([(1, 0), (2, 0)]),
       fortran=st.booleans(), deflate=st.booleans())
def test_crafted_headers_load_or_raise_checkpoint_error(descr, shape, extra, version, fortran, deflate):
    itemsize = np.dtype(descr).itemsize if descr != "|O" else 8
    n = int(np.prod(shape, dtype=object)) * itemsize if shape else itemsize
    payload = bytes(max(0, min(n, 4096) + extra))
    members = {"__skillworks__.npy": _meta_member(config=_q_config()), "q.npy": _npy(descr, shape, payload, version, fortran)}
    data = _npz(members, zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED)
    _outcome(data, QLearning.load)
    try:
        checkpoint.load(io_path(data))
    except CheckpointError:
        pass


def io_path(data: bytes) -> Path:
    path = _DIR / "crafted.npz"
    path.write_bytes(data)
    return path


# ---------------------------------------------------------------------- tampered configs
JSON = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=4),
                    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=4), c, max_size=3),
                    max_leaves=6)
HUGE = st.sampled_from([10**6, 10**9, 10**12, 2**63, -1, 0, True])


def _tampered(config: dict, data) -> dict:
    config = json.loads(json.dumps(config))
    for _ in range(data.draw(st.integers(1, 4))):
        keys = sorted(config)
        key = data.draw(st.sampled_from(keys)) if keys else "n_states"
        how = data.draw(st.sampled_from(["drop", "junk", "huge"]))
        if how == "drop":
            config.pop(key, None)
        elif how == "junk":
            config[key] = data.draw(JSON)
        else:
            config[key] = data.draw(HUGE)
    return config


@given(name=st.sampled_from(sorted(REAL)), data=st.data())
def test_tampered_configs_load_or_raise_checkpoint_error(name, data):
    raw, loader = REAL[name]
    meta, arrays = checkpoint.load(_DIR / f"{name}.npz")
    config = _tampered(meta["config"], data)
    if "__protocol__" in meta["config"] and data.draw(st.booleans()):
        config["__protocol__"] = _tampered(meta["config"]["__protocol__"], data)
    path = checkpoint.save(_DIR / "tampered", meta["kind"], meta["version"], config, arrays)
    _outcome(path.read_bytes(), loader)


@given(name=st.sampled_from(["dmp", "mlp"]), key=st.sampled_from(["n_basis", "n_dims", "obs_dim", "n_actions", "hidden"]),
       value=st.sampled_from([10**5, 10**7, 10**9, 10**12, [10**5, 10**5], [10**9], [2] * 100]))
def test_huge_sizes_in_configs_are_refused_before_building(name, key, value):
    meta, arrays = checkpoint.load(_DIR / f"{name}.npz")
    config = dict(meta["config"]) | {key: value}
    path = checkpoint.save(_DIR / "huge", meta["kind"], meta["version"], config, arrays)
    tracemalloc.start()
    try:
        result = _outcome(path.read_bytes(), LOADERS[name])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20
    if key in meta["config"]:
        assert isinstance(result, CheckpointError)


# ---------------------------------------------------------------------- the reported attacks
def test_header_declaring_1e11_float64_is_refused_without_allocating(tmp_path):
    members = {"__skillworks__.npy": _meta_member(config=_q_config()), "q.npy": _npy("<f8", (10**11,), bytes(64))}
    path = tmp_path / "bomb.npz"
    path.write_bytes(_npz(members))
    assert path.stat().st_size < 2000
    tracemalloc.start()
    try:
        with pytest.raises(CheckpointError, match=r"declares shape \(100000000000,\).*max_bytes"):
            QLearning.load(path)
        assert tracemalloc.get_traced_memory()[1] < 16 * 2**20
    finally:
        tracemalloc.stop()


def test_deflate_bomb_is_refused_from_the_zip_directory(tmp_path):
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("__skillworks__.npy", _meta_member(config=_q_config()))
        z.writestr("q.npy", _npy("<f8", (40 * 2**20 // 8,), bytes(40 * 2**20)))  # 40 MB of zeros → ~40 kB
    assert path.stat().st_size < 200_000
    tracemalloc.start()
    try:
        with pytest.raises(CheckpointError, match="max_ratio"):
            QLearning.load(path)
        assert tracemalloc.get_traced_memory()[1] < 16 * 2**20
    finally:
        tracemalloc.stop()
    with pytest.raises(CheckpointError, match="max_bytes"):           # the size limit holds on its own
        checkpoint.load(path, max_ratio=1e9, max_bytes=2**20)
    meta, arrays = checkpoint.load(path, max_ratio=1e9)                # a caller can raise the limits
    assert arrays["q"].shape == (40 * 2**20 // 8,)


def test_limits_are_arguments_a_caller_can_raise(tmp_path):
    path = checkpoint.save(tmp_path / "big", "thing", 1, {}, {"a": np.zeros(1000), "b": np.zeros(1000)})
    with pytest.raises(CheckpointError, match="max_bytes"):
        checkpoint.load(path, max_bytes=4000)
    with pytest.raises(CheckpointError, match="max_total_bytes"):
        checkpoint.load(path, max_total_bytes=12000)
    with pytest.raises(CheckpointError, match="max_members"):
        checkpoint.load(path, max_members=2)
    assert checkpoint.load(path)[1]["a"].shape == (1000,)


def test_class_loaders_take_limits_raised_by_the_context_manager(tmp_path):
    """``QLearning.load`` takes no limit arguments: ``checkpoint.limits`` lowers or raises them for it."""
    path = QLearning(3000, 12, seed=0).save(tmp_path / "q")             # a 288,000-byte table
    with checkpoint.limits(max_bytes=100_000):
        with pytest.raises(CheckpointError, match="max_bytes"):
            QLearning.load(path)
    assert QLearning.load(path).q.shape == (3000, 12)                   # the defaults are back after the block
    with checkpoint.limits(max_bytes=100_000), checkpoint.limits(max_bytes=10**6):
        assert QLearning.load(path).q.shape == (3000, 12)               # the innermost block wins
    with pytest.raises(TypeError, match="unknown checkpoint limit"):
        with checkpoint.limits(max_size=1):
            pass


@pytest.mark.parametrize("field, value", [("version", True), ("version", 2.0), ("format", True), ("format", "1")])
def test_version_and_format_must_be_integers_not_bools(tmp_path, field, value):
    doc = {"format": 1, "kind": "learner.tabular_q", "version": 2, "config": _q_config()} | {field: value}
    buf = io.BytesIO()
    np.save(buf, np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8))
    path = tmp_path / "c.npz"
    path.write_bytes(_npz({"__skillworks__.npy": buf.getvalue(), "q.npy": _npy("<f8", (6, 3), bytes(144))}))
    with pytest.raises(CheckpointError, match="integer version|format"):
        QLearning.load(path)


@pytest.mark.parametrize("content", [b"", b"hello, not a zip", b"\x80\x04\x95" + bytes(40), b"\x93NUMPY" + bytes(100)])
def test_non_zip_file_says_not_a_zip(tmp_path, content):
    path = tmp_path / "c.npz"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match="not a zip archive, so not a readable checkpoint") as info:
        checkpoint.load(path)
    assert "pickle" not in str(info.value).replace(str(path), "")


@pytest.mark.parametrize("dtype", [np.complex128, "U3", "S3", "datetime64[s]", "timedelta64[s]", "V8",
                                   [("a", "<f8")]])
def test_non_real_tables_are_refused(tmp_path, dtype):
    path = checkpoint.save(tmp_path / "q", "learner.tabular_q", 2, _q_config(), {"q": np.zeros((6, 3), dtype=dtype)})
    with pytest.raises(CheckpointError, match="only real numeric"):
        QLearning.load(path)


def test_integer_table_where_floats_are_expected_is_refused_by_the_loader(tmp_path):
    path = checkpoint.save(tmp_path / "q", "learner.tabular_q", 2, _q_config(), {"q": np.zeros((6, 3), dtype=np.int64)})
    with pytest.raises(CheckpointError, match="array 'q' has dtype int64"):
        QLearning.load(path)


def test_foreign_generator_state_is_a_checkpoint_error(tmp_path):
    meta, arrays = checkpoint.load(_DIR / "q.npz")
    config = json.loads(json.dumps(meta["config"]))
    config["__protocol__"]["rng_state"] = {"bit_generator": "MT19937", "state": {"key": [1, 2], "pos": 3}}
    path = checkpoint.save(tmp_path / "q", meta["kind"], meta["version"], config, arrays)
    with pytest.raises(CheckpointError, match="generator state is not a PCG64 state"):
        QLearning.load(path)
    config["__protocol__"]["rng_state"] = {"bit_generator": "PCG64", "state": {"state": "x", "inc": 1},
                                           "has_uint32": 0, "uinteger": 0}
    path = checkpoint.save(tmp_path / "q", meta["kind"], meta["version"], config, arrays)
    with pytest.raises(CheckpointError, match="does not fit a PCG64"):
        QLearning.load(path)


@pytest.mark.parametrize("key, value, message", [("n_states", 10**9, "outside"), ("n_states", True, "integer"),
                                                 ("n_actions", "3", "integer"), ("class", None, "not a QLearning")])
def test_tampered_sizes_name_the_key(tmp_path, key, value, message):
    meta, arrays = checkpoint.load(_DIR / "q.npz")
    path = checkpoint.save(tmp_path / "q", meta["kind"], meta["version"], meta["config"] | {key: value}, arrays)
    with pytest.raises(CheckpointError, match=message):
        QLearning.load(path)


def test_size_helper():
    assert checkpoint.size({"n": 5}, "n", 10) == 5
    for config, match in (({}, "no 'n'"), ({"n": True}, "integer"), ({"n": 5.0}, "integer"), ({"n": 11}, "outside"),
                          ({"n": 0}, "outside")):
        with pytest.raises(CheckpointError, match=match):
            checkpoint.size(config, "n", 10)
    with pytest.raises(CheckpointError, match="hidden"):
        checkpoint.check_sizes({"hidden": [10**5, 10**5]})
    with pytest.raises(CheckpointError, match="elements"):
        checkpoint.check_sizes({"policy": {"n_states": 10**6, "n_actions": 10**3}})
    checkpoint.check_sizes({"n_states": 104, "n_actions": 12, "hidden": [64, 64], "seed": 2**40})
