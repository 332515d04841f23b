"""The one checkpoint format: pickle payloads refused unexecuted, bad files → CheckpointError,
and save → load → identical actions for every learner, estimator and skill that saves."""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

from options.core import checkpoint
from options.core.checkpoint import CheckpointError


class _Payload:
    """Unpickling this writes a marker file: proof that loading executed code."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _meta(kind="thing", version=1, fmt=checkpoint.FORMAT) -> np.ndarray:
    text = json.dumps({"format": fmt, "kind": kind, "version": version, "config": {}})
    return np.frombuffer(text.encode(), dtype=np.uint8)


# --------------------------------------------------------------------------- format and safety

def test_round_trip_of_arrays_and_config(tmp_path):
    arrays = {"q": np.arange(12.0).reshape(3, 4), "n": np.array([1, 2], dtype=np.int64)}
    path = checkpoint.save(tmp_path / "c", "thing", 2, {"alpha": 0.125, "names": ["a", "b"]}, arrays)
    assert path.name == "c.npz"
    meta, loaded = checkpoint.load(tmp_path / "c", kind="thing", versions=(1, 2))
    assert meta == {"format": checkpoint.FORMAT, "kind": "thing", "version": 2,
                    "config": {"alpha": 0.125, "names": ["a", "b"]}}
    assert set(loaded) == set(arrays)
    for k in arrays:
        np.testing.assert_array_equal(loaded[k], arrays[k])
        assert loaded[k].dtype == arrays[k].dtype


def test_object_array_with_pickle_payload_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "executed"
    evil = np.empty(1, dtype=object)
    evil[0] = _Payload(marker)
    path = tmp_path / "evil.npz"
    np.savez(path, **{checkpoint.META_KEY: _meta(), "q": evil})
    assert not marker.exists()
    pickle.loads(pickle.dumps(_Payload(marker)))   # the payload works: unpickling it does write the marker
    assert marker.exists()
    marker.unlink()
    with pytest.raises(CheckpointError, match="pickle"):
        checkpoint.load(path)
    assert not marker.exists()


def test_plain_pickle_named_npz_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "executed"
    path = tmp_path / "evil.npz"
    path.write_bytes(pickle.dumps({"q": _Payload(marker)}))
    with pytest.raises(CheckpointError, match="not a zip archive, so not a readable checkpoint"):
        checkpoint.load(path)
    assert not marker.exists()


def test_saving_an_object_array_is_refused(tmp_path):
    with pytest.raises(CheckpointError, match="dtype object"):
        checkpoint.save(tmp_path / "c", "thing", 1, {}, {"x": np.array([{"a": 1}], dtype=object)})
    with pytest.raises(CheckpointError, match="reserved"):
        checkpoint.save(tmp_path / "c", "thing", 1, {}, {checkpoint.META_KEY: np.zeros(1)})


@pytest.mark.parametrize("damage", ["truncate", "garbage", "flip", "empty"])
def test_corrupted_file_raises_checkpoint_error(tmp_path, damage):
    path = checkpoint.save(tmp_path / "c", "thing", 1, {}, {"q": np.random.default_rng(0).random((50, 50))})
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "garbage":
        data = bytearray(np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    elif damage == "flip":   # inside the q array's compressed-free payload: the CRC check fails
        data[len(data) // 3] ^= 0xFF
    else:
        data = bytearray()
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError):
        checkpoint.load(path)


def test_not_a_skillworks_checkpoint(tmp_path):
    np.savez(tmp_path / "plain.npz", q=np.zeros(3))
    with pytest.raises(CheckpointError, match="not a Skillworks checkpoint"):
        checkpoint.load(tmp_path / "plain.npz")
    np.savez(tmp_path / "badmeta.npz", **{checkpoint.META_KEY: np.frombuffer(b"{nope", dtype=np.uint8)})
    with pytest.raises(CheckpointError, match="corrupted metadata"):
        checkpoint.load(tmp_path / "badmeta.npz")
    np.savez(tmp_path / "future.npz", **{checkpoint.META_KEY: _meta(fmt=99)})
    with pytest.raises(CheckpointError, match="format 99"):
        checkpoint.load(tmp_path / "future.npz")


def test_wrong_kind_and_wrong_version(tmp_path):
    checkpoint.save(tmp_path / "c", "learner.tabular_q", 3, {}, {})
    with pytest.raises(CheckpointError, match="expected a 'dmp'"):
        checkpoint.load(tmp_path / "c.npz", kind="dmp")
    with pytest.raises(CheckpointError, match=r"version 3, supported \[1, 2\]"):
        checkpoint.load(tmp_path / "c.npz", kind="learner.tabular_q", versions=(1, 2))


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        checkpoint.load(tmp_path / "absent.npz")


def test_save_is_atomic_and_leaves_no_temp_file(tmp_path):
    checkpoint.save(tmp_path / "c", "thing", 1, {}, {"q": np.zeros(2)})
    checkpoint.save(tmp_path / "c", "thing", 1, {}, {"q": np.ones(2)})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.npz"]
    np.testing.assert_array_equal(checkpoint.load(tmp_path / "c.npz")[1]["q"], np.ones(2))
    with zipfile.ZipFile(tmp_path / "c.npz") as z:
        assert all(not n.endswith(".pkl") for n in z.namelist())


# --------------------------------------------------------------------------- round-trips: identical actions

def _same_actions(a, b, observations, act):
    return [act(a, o) for o in observations] == [act(b, o) for o in observations]


@pytest.mark.parametrize("cls_name", ["QLearning", "SARSA"])
def test_tabular_learners_act_identically_after_load(tmp_path, cls_name):
    from options import learners

    cls = getattr(learners, cls_name)
    learner = cls(104, 12, alpha=0.125, epsilon=0.3, seed=5)
    learner.q[:] = np.random.default_rng(0).normal(size=learner.q.shape)
    learner.rng.random(17)                                    # the generator has moved on
    loaded = cls.load(learner.save(tmp_path / "q"))
    assert type(loaded) is cls
    np.testing.assert_array_equal(loaded.q, learner.q)
    states = list(range(104)) * 3
    assert _same_actions(learner, loaded, states, lambda l, s: l.predict(s, deterministic=True))
    assert _same_actions(learner, loaded, states, lambda l, s: l.act(s, None))   # ε-greedy draws too


def test_intra_option_q_acts_identically_after_load(tmp_path):
    from options.room_options import hallway_options
    from options.intra import IntraOptionQLearning
    from options.models import primitive_options
    from worlds.layouts import FOUR_ROOMS

    options = primitive_options(len(FOUR_ROOMS.cells), 4) \
        + hallway_options(FOUR_ROOMS)
    learner = IntraOptionQLearning(options, 4, alpha=0.2, epsilon=0.2, seed=1)
    learner.q[:] = np.random.default_rng(2).normal(size=learner.q.shape)
    loaded = IntraOptionQLearning.load(learner.save(tmp_path / "iq"), options=options)
    states = list(range(learner.q.shape[0]))
    assert _same_actions(learner, loaded, states, lambda l, s: l.predict(s, deterministic=True))
    with pytest.raises(CheckpointError, match="saved for options"):
        IntraOptionQLearning.load(tmp_path / "iq.npz", options=options[:-1])


def test_tabular_option_critic_acts_identically_after_load(tmp_path):
    from options.critic import TabularOptionCritic
    from worlds.grid import GridWorld

    env = GridWorld()
    learner = TabularOptionCritic(env, n_options=4, seed=3)
    rng = np.random.default_rng(4)
    for name in ("q_u", "q_omega", "theta", "vartheta"):
        getattr(learner, name)[:] = rng.normal(size=getattr(learner, name).shape)
    loaded = TabularOptionCritic.load(learner.save(tmp_path / "oc"), env=env)

    def rollout(l):
        option, out = None, []
        for s in list(range(env.observation_space.n)) * 2:
            action, option = l.predict(s, state=option, deterministic=True)
            out.append((action, option))
        return out

    assert rollout(learner) == rollout(loaded)


@pytest.mark.parametrize("name", ["mc", "td0", "nstep", "tdlambda", "linear_td0"])
def test_estimators_value_identically_after_load(tmp_path, name):
    from options.core import values as V
    from options.core.transition import Transition

    features = lambda s: np.eye(6)[int(s)] * 0.5 + 0.1   # noqa: E731
    make = {
        "mc": lambda: V.MonteCarlo(V.Tabular(6), first_visit=False),
        "td0": lambda: V.TD0(V.Tabular(6), alpha=0.1),
        "nstep": lambda: V.NStepTD(V.Tabular(6), n=3, alpha=0.1),
        "tdlambda": lambda: V.TDLambda(V.Tabular(6), lam=0.8, alpha=0.1),
        "linear_td0": lambda: V.TD0(V.Linear(features, 6), alpha=0.1),
    }[name]
    est = make()
    rng = np.random.default_rng(0)
    for _ in range(30):                                       # a few random-walk episodes
        s = 3
        while True:
            s2 = s + (1 if rng.random() < 0.5 else -1)
            done = s2 in (0, 5)
            est.update(Transition.step(s, 0, float(s2 == 5), s2, 0.9, done, False))
            if done:
                break
            s = s2
    path = est.save(tmp_path / name)
    loaded = V.load_estimator(path, features=features if name.startswith("linear") else None)
    assert type(loaded) is type(est)
    assert [loaded.value(s) for s in range(6)] == [est.value(s) for s in range(6)]


@pytest.mark.parametrize("name", ["dmp", "linear", "stable_linear", "mlp", "softmax", "gaussian"])
def test_skills_act_identically_after_load(tmp_path, name):
    from skills import dmp, policies

    make = {
        "dmp": lambda: dmp.DMP(2, n_basis=10, start=[0.0, 0.0], goal=[1.0, 0.5]),
        "linear": lambda: policies.LinearPolicy(4, 2),
        "stable_linear": lambda: policies.StableLinearPolicy(2),
        "mlp": lambda: policies.MLPPolicy(4, 3, seed=1),
        "softmax": lambda: policies.SoftmaxPolicy(seed=1),
        "gaussian": lambda: policies.GaussianPolicy(4, 2, seed=1),
    }[name]
    skill = make()
    skill.set_params(np.random.default_rng(0).normal(size=skill.n_params) * 0.3)
    loaded = type(skill).load(skill.save(tmp_path / name))
    np.testing.assert_array_equal(loaded.get_params(), skill.get_params())
    rng = np.random.default_rng(1)
    dim = {"dmp": 4, "stable_linear": 4, "softmax": 2}.get(name, 4)
    observations = [rng.normal(size=dim) for _ in range(20)]
    if name == "dmp":
        skill.reset(observations[0])
        loaded.reset(observations[0])
    for obs in observations:
        if hasattr(skill, "generator"):
            a, b = skill.act(obs, deterministic=True), loaded.act(obs, deterministic=True)
        else:
            a, b = skill.act(obs), loaded.act(obs)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_skill_of_another_kind_is_refused(tmp_path):
    from skills import dmp, policies

    path = policies.LinearPolicy(4, 2).save(tmp_path / "lin")
    with pytest.raises(CheckpointError, match="expected a 'dmp'"):
        dmp.DMP.load(path)


def test_torch_option_critic_acts_identically_after_load(tmp_path):
    import gymnasium as gym
    import torch

    from options.critic import TorchOptionCritic

    env = gym.make("CartPole-v1")
    learner = TorchOptionCritic(env, n_options=3, hidden=(16,), seed=0)
    with torch.no_grad():
        for p in learner.net.parameters():
            p.add_(torch.randn_like(p) * 0.5)
    loaded = TorchOptionCritic.load(learner.save(tmp_path / "toc"), env=env)
    rng = np.random.default_rng(0)
    observations = [rng.normal(size=4) for _ in range(40)]

    def rollout(l):
        option, out = None, []
        for obs in observations:
            action, option = l.predict(obs, state=option, deterministic=True)
            out.append((action, option))
        return out

    assert rollout(learner) == rollout(loaded)


def _roll_option_critic(learner, states):
    option, out = None, []
    for s in states:
        action, option = learner.predict(s, state=option, deterministic=False)
        out.append((action, option))
    return out


def test_tabular_option_critic_samples_identically_after_load(tmp_path):
    from options.critic import TabularOptionCritic
    from worlds.grid import GridWorld

    env = GridWorld()
    learner = TabularOptionCritic(env, n_options=4, seed=3)
    learner.theta[:] = np.random.default_rng(1).normal(size=learner.theta.shape)
    learner.rng.random(5)
    loaded = TabularOptionCritic.load(learner.save(tmp_path / "oc"), env=env)
    states = list(range(env.observation_space.n))
    assert _roll_option_critic(learner, states) == _roll_option_critic(loaded, states)


def test_intra_option_q_samples_identically_after_load(tmp_path):
    from options.room_options import hallway_options
    from options.intra import IntraOptionQLearning
    from options.models import primitive_options
    from worlds.layouts import FOUR_ROOMS

    options = primitive_options(len(FOUR_ROOMS.cells), 4) + hallway_options(FOUR_ROOMS)
    learner = IntraOptionQLearning(options, 4, epsilon=0.5, seed=1)
    learner.rng.random(3)
    loaded = IntraOptionQLearning.load(learner.save(tmp_path / "iq"), options=options)
    assert [learner.act(s) for s in range(104)] == [loaded.act(s) for s in range(104)]


@pytest.mark.parametrize("name", ["mlp", "softmax", "gaussian"])
def test_torch_policies_sample_identically_after_load(tmp_path, name):
    from skills import policies

    skill = {"mlp": lambda: policies.MLPPolicy(4, 3, seed=1), "softmax": lambda: policies.SoftmaxPolicy(seed=1),
             "gaussian": lambda: policies.GaussianPolicy(4, 2, seed=1)}[name]()
    dim = 2 if name == "softmax" else 4
    skill.act(np.zeros(dim))                                   # the sampler has moved on
    loaded = type(skill).load(skill.save(tmp_path / name))
    rng = np.random.default_rng(0)
    for obs in (rng.normal(size=dim) for _ in range(10)):
        np.testing.assert_array_equal(np.asarray(skill.act(obs)), np.asarray(loaded.act(obs)))


def test_linear_q_learning_acts_identically_after_load(tmp_path):
    from options.learners import LinearQLearning

    features = lambda s: np.cos(np.arange(8) * (int(s) + 1) / 7.0)   # noqa: E731
    learner = LinearQLearning(features, 8, 5, epsilon=0.3, seed=2)
    learner.weights[:] = np.random.default_rng(0).normal(size=learner.weights.shape)
    learner.rng.random(9)
    loaded = LinearQLearning.load(learner.save(tmp_path / "lq"), features=features)
    states = list(range(30)) * 2
    assert _same_actions(learner, loaded, states, lambda l, s: l.predict(s, deterministic=True))
    assert _same_actions(learner, loaded, states, lambda l, s: l.act(s, None))


@pytest.mark.parametrize("with_baseline", [False, True])
def test_option_policy_gradient_acts_identically_after_load(tmp_path, with_baseline):
    from options.gradient import OptionPolicyGradient
    from options.core.values import TD0, Tabular

    baseline = TD0(Tabular(20), alpha=0.1) if with_baseline else None
    learner = OptionPolicyGradient(6, n_states=20, baseline=baseline, seed=4)
    rng = np.random.default_rng(0)
    learner.policy.theta[...] = rng.normal(size=learner.policy.theta.shape)
    learner.rng.random(5)
    if with_baseline:
        baseline.weights[:] = rng.normal(size=20)
    loaded = OptionPolicyGradient.load(learner.save(tmp_path / "pg"))
    states = list(range(20)) * 3
    assert _same_actions(learner, loaded, states, lambda l, s: l.predict(s, deterministic=True))
    if with_baseline:
        assert [loaded.baseline.value(s) for s in range(20)] == [baseline.value(s) for s in range(20)]


def test_logistic_region_decides_identically_after_load(tmp_path):
    from options.regions import LogisticRegion

    region = LogisticRegion("near-goal", np.array([1.5, -2.0, 0.25]), bias=0.3, threshold=0.6)
    loaded = LogisticRegion.load(region.save(tmp_path / "region"))
    points = np.random.default_rng(0).normal(size=(50, 3))
    assert [loaded.probability(p) for p in points] == [region.probability(p) for p in points]
    assert loaded.name == "near-goal"


def test_option_policy_gradient_samples_identically_after_load(tmp_path):
    from options.gradient import OptionPolicyGradient

    learner = OptionPolicyGradient(6, n_states=20, seed=4)
    learner.policy.theta[...] = np.random.default_rng(0).normal(size=learner.policy.theta.shape)
    learner.rng.random(5)
    loaded = OptionPolicyGradient.load(learner.save(tmp_path / "pg"))
    assert _same_actions(learner, loaded, list(range(20)) * 3, lambda l, s: l.act(s))


def test_damaged_array_header_is_unreadable_not_called_a_pickle(tmp_path):
    path = checkpoint.save(tmp_path / "c", "thing", 1, {}, {"q": np.zeros(4)})
    with zipfile.ZipFile(path) as z:                     # damage q's .npy header, rewrite with valid CRCs
        members = {n: z.read(n) for n in z.namelist()}
    assert b"{'descr'" in members["q.npy"]
    members["q.npy"] = members["q.npy"].replace(b"{'descr'", b"{'dexxx'")
    with zipfile.ZipFile(path, "w") as z:
        for n, m in members.items():
            z.writestr(n, m)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        checkpoint.load(path)


@pytest.mark.parametrize("meta", [[1, 2], {"format": 1, "kind": "x", "version": "1", "config": {}},
                                  {"format": 1, "kind": "x", "version": 1}])
def test_metadata_of_the_wrong_shape(tmp_path, meta):
    np.savez(tmp_path / "m.npz", **{checkpoint.META_KEY: np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)})
    with pytest.raises(CheckpointError, match="corrupted metadata"):
        checkpoint.load(tmp_path / "m.npz")


def test_torch_option_critic_samples_identically_after_load(tmp_path):
    import gymnasium as gym

    from options.critic import TorchOptionCritic

    env = gym.make("CartPole-v1")
    learner = TorchOptionCritic(env, n_options=3, hidden=(16,), seed=0)
    learner.rng.random(7)
    loaded = TorchOptionCritic.load(learner.save(tmp_path / "toc"), env=env)
    observations = [np.random.default_rng(i).normal(size=4) for i in range(40)]
    assert _roll_option_critic(learner, observations) == _roll_option_critic(loaded, observations)
