"""DDPG: the critic target and the soft update against hand computation, the replay ring buffer, the action
scaling to the Box bounds, the noise processes, save/load, a short learn on Pendulum-v1 and bad input."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from options.core.checkpoint import CheckpointError
from skills.ddpg import DDPG, DDPGConfig, ReplayBuffer, soft_update
from worlds.pendulum import PendulumEnv

LOW, HIGH = np.array([-1.0, 0.0], np.float32), np.array([3.0, 10.0], np.float32)


class Drift(gym.Env):
    """A 2-d action in the asymmetric box [−1, 3] × [0, 10] moves a point; terminates after ``end`` steps.

    An action outside the box raises, so a learner that steps beyond its bounds fails loudly.
    """

    def __init__(self, end: int = 7):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float64)
        self.action_space = gym.spaces.Box(LOW, HIGH, dtype=np.float32)
        self.end, self.x, self.t = end, np.zeros(3), 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = self.np_random.normal(size=3), 0
        return self.x.copy(), {}

    def step(self, action):
        if not self.action_space.contains(np.asarray(action)):
            raise ValueError(f"action {action!r} outside the box")
        self.x = self.x + np.array([action[0], action[1] / 10, 0.0]) - 0.1 * self.x
        self.t += 1
        return self.x.copy(), -float(self.x @ self.x), self.t >= self.end, False, {}


def small(env, **kw) -> DDPG:
    kw = {"hidden": (8, 8), "learning_starts": 10, "batch_size": 8, "buffer_size": 500} | kw
    return DDPG(env, seed=kw.pop("seed", 0), **kw)


def forward(net: nn.Module, x: np.ndarray, squash: bool) -> np.ndarray:
    """The ReLU MLP ``net`` evaluated in float64 numpy from its Linear layers (tanh after the last if ``squash``)."""
    layers = [m for m in net.modules() if isinstance(m, nn.Linear)]
    h = np.asarray(x, float)
    for i, layer in enumerate(layers):
        h = h @ layer.weight.detach().numpy().astype(float).T + layer.bias.detach().numpy().astype(float)
        if i < len(layers) - 1:
            h = np.maximum(h, 0.0)
    return np.tanh(h) if squash else h


def perturb(net: nn.Module, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=g))


def test_critic_target_equals_the_formula_by_hand_for_terminated_and_truncated_rows():
    learner = small(Drift(), gamma=0.9)
    perturb(learner.actor_target, 1)
    perturb(learner.critic_target, 2)
    rng = np.random.default_rng(0)
    rewards = np.array([1.0, -2.0, 0.5, 3.0], np.float32)
    next_obs = rng.normal(size=(4, 3)).astype(np.float32)
    terminated = np.array([0.0, 1.0, 0.0, 1.0], np.float32)        # rows 0, 2: truncated or running: bootstrap
    mu = forward(learner.actor_target, next_obs, squash=True)
    q = forward(learner.critic_target, np.hstack([next_obs, mu]), squash=False)[:, 0]
    by_hand = rewards + 0.9 * (1 - terminated) * q
    y = learner.targets(rewards, next_obs, terminated)
    np.testing.assert_allclose(y, by_hand, rtol=1e-5, atol=1e-5)
    assert y[1] == rewards[1] and y[3] == rewards[3]                # terminated: no bootstrap at all
    assert abs(y[0] - rewards[0]) > 1e-3                            # the online nets are not the target nets
    online = forward(learner.critic, np.hstack([next_obs, forward(learner.actor, next_obs, True)]), False)[:, 0]
    assert not np.allclose(rewards + 0.9 * (1 - terminated) * online, y)


def test_train_step_regresses_on_that_target_and_then_soft_updates_both_targets():
    learner = small(Drift(), tau=0.25)
    perturb(learner.critic_target, 3)
    rng = np.random.default_rng(1)
    batch = {"obs": rng.normal(size=(8, 3)), "actions": rng.uniform(-1, 1, (8, 2)), "rewards": rng.normal(size=8),
             "next_obs": rng.normal(size=(8, 3)), "terminated": (rng.random(8) < 0.5).astype(float)}
    batch = {k: v.astype(np.float32) for k, v in batch.items()}
    y = learner.targets(batch["rewards"], batch["next_obs"], batch["terminated"])
    q = forward(learner.critic, np.hstack([batch["obs"], batch["actions"]]), False)[:, 0]
    old_targets = [p.detach().clone()
                   for p in (*learner.critic_target.parameters(), *learner.actor_target.parameters())]
    critic_loss, _ = learner.train_step(batch)
    assert critic_loss == pytest.approx(np.mean((q - y) ** 2), rel=1e-5)
    online = [*learner.critic.parameters(), *learner.actor.parameters()]
    targets = [*learner.critic_target.parameters(), *learner.actor_target.parameters()]
    for new, old, target in zip(online, old_targets, targets):
        np.testing.assert_allclose(target.numpy(), 0.25 * new.detach().numpy() + 0.75 * old.numpy(), atol=1e-6)


def test_soft_update_is_polyak_averaging_exactly():
    source, target = nn.Linear(3, 2), nn.Linear(3, 2)
    with torch.no_grad():                                # dyadic values: τθ + (1 − τ)θ' is exact in float32
        for i, (p, q) in enumerate(zip(source.parameters(), target.parameters())):
            p.copy_(torch.arange(p.numel(), dtype=torch.float32).reshape(p.shape) / 8 - i)
            q.copy_(torch.full(p.shape, 2.0 + i))
    expected = [0.25 * p.detach().clone() + 0.75 * q.detach().clone()
                for p, q in zip(source.parameters(), target.parameters())]
    soft_update(source, target, 0.25)
    for q, e in zip(target.parameters(), expected):
        assert torch.equal(q, e)
    soft_update(source, target, 1.0)                     # τ = 1 copies
    assert all(torch.equal(p, q) for p, q in zip(source.parameters(), target.parameters()))


def test_replay_buffer_wraps_and_samples_only_stored_rows():
    buf = ReplayBuffer(5, 2, 1)
    for i in range(3):
        buf.add([i, i], [i / 10], i, [i + 1, i + 1], i == 2)
    draws = buf.sample(2000, np.random.default_rng(0))
    assert set(draws["rewards"].tolist()) == {0.0, 1.0, 2.0}    # the 3 stored rows, each drawn; never an empty row
    assert np.array_equal(draws["obs"][:, 0], draws["rewards"]) and np.array_equal(draws["next_obs"][:, 0],
                                                                                    draws["rewards"] + 1)
    assert np.array_equal(draws["terminated"], (draws["rewards"] == 2).astype(np.float32))
    for i in range(3, 7):
        buf.add([i, i], [i / 10], i, [i + 1, i + 1], False)
    assert len(buf) == 5 and buf.pos == 2
    assert buf.rewards.tolist() == [5, 6, 2, 3, 4]               # rows 0, 1 overwritten by the 6th and 7th
    assert set(buf.sample(2000, np.random.default_rng(1))["rewards"].tolist()) == {2, 3, 4, 5, 6}
    with pytest.raises(ValueError, match="empty replay buffer"):
        ReplayBuffer(3, 1, 1).sample(1, np.random.default_rng(0))


def test_budget_cut_bootstraps_and_termination_does_not_in_the_buffer():
    env = Drift(end=7)
    learner = small(env, learning_starts=1000).learn(env, total_steps=10)   # 7 steps, then 3 cut by the budget
    assert [s["success"] for s in learner.episode_stats] == [True, False]
    assert [s["truncated"] for s in learner.episode_stats] == [False, True]
    assert learner.buffer.terminated[:10].tolist() == [0] * 6 + [1] + [0] * 3


def test_deterministic_predict_is_the_actor_output_scaled_to_the_bounds():
    env = Drift()
    learner = small(env)
    perturb(learner.actor, 4)
    obs = np.random.default_rng(2).normal(size=(20, 3))
    u = forward(learner.actor, obs, squash=True)
    expected = LOW + (u + 1) / 2 * (HIGH - LOW)
    batch, state = learner.predict(obs, deterministic=True)
    assert state is None and batch.shape == (20, 2) and batch.dtype == np.float32
    np.testing.assert_allclose(batch, expected, rtol=1e-5, atol=1e-5)
    for o, a in zip(obs, batch):
        single = learner.predict(o, deterministic=True)[0]
        assert single.shape == (2,) and env.action_space.contains(single)
        np.testing.assert_allclose(single, a, rtol=1e-5, atol=1e-5)         # batched float32 kernels may differ
    assert np.array_equal(learner.to_env(np.array([[-1.0, -1.0], [1.0, 1.0]])), [LOW, HIGH])
    noisy = np.array([learner.predict(obs[0], deterministic=False)[0] for _ in range(200)])
    assert all(env.action_space.contains(a) for a in noisy) and noisy.std(axis=0).min() > 0


def test_exploration_stays_within_the_box_even_with_huge_noise():
    env = PendulumEnv(continuous=True, max_steps=20)              # raises on a torque outside [−5, 5]
    learner = small(env, noise_sigma=50.0).learn(env, total_steps=60)
    assert learner.num_timesteps == 60 and np.abs(learner.buffer.actions[:60]).max() == 1.0


def test_ornstein_uhlenbeck_noise_has_its_autocorrelation_and_stationary_variance():
    learner = small(Drift(), noise="ou", noise_sigma=0.5, ou_theta=10.0, ou_dt=0.01)   # x ← 0.9·x + 0.05·N(0, 1)
    x = np.array([learner.noise() for _ in range(40000)])[2000:, 0]
    assert np.corrcoef(x[:-1], x[1:])[0, 1] == pytest.approx(0.9, abs=0.02)
    assert x.var() == pytest.approx(0.05 ** 2 / (1 - 0.9 ** 2), rel=0.1)
    gauss = small(Drift(), noise_sigma=0.3)
    g = np.array([gauss.noise() for _ in range(20000)])
    assert g.std() == pytest.approx(0.3, rel=0.03) and abs(np.corrcoef(g[:-1, 0], g[1:, 0])[0, 1]) < 0.03


@pytest.mark.parametrize("noise", ["normal", "ou"])
def test_save_load_round_trip_predicts_and_continues_identically(tmp_path, noise):
    env = Drift()
    learner = small(env, noise=noise).learn(env, total_steps=40)
    twin = copy.deepcopy(env)
    loaded = DDPG.load(learner.save(tmp_path / "ddpg"))
    obs = np.random.default_rng(3).normal(size=(10, 3))
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], learner.predict(obs, deterministic=True)[0])
    assert np.array_equal(loaded.predict(obs, deterministic=False)[0], learner.predict(obs, deterministic=False)[0])
    assert len(loaded.buffer) == 40 and np.array_equal(loaded.buffer.obs[:40], learner.buffer.obs[:40])
    learner.learn(env, total_steps=30)
    loaded.learn(twin, total_steps=30)
    assert loaded.episode_stats == learner.episode_stats
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], learner.predict(obs, deterministic=True)[0])
    again = DDPG.load(learner.save(tmp_path / "ddpg2"), env=Drift())          # with the world given
    assert np.array_equal(again.predict(obs, deterministic=True)[0], learner.predict(obs, deterministic=True)[0])


def test_a_corrupted_checkpoint_is_a_checkpoint_error(tmp_path):
    env = Drift()
    path = small(env).learn(env, total_steps=20).save(tmp_path / "ddpg")
    with np.load(path) as data:
        arrays = dict(data)
    arrays["actor/0.0.weight"] = arrays["actor/0.0.weight"][:, :2]
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(CheckpointError, match="actor/0.0.weight"):
        DDPG.load(tmp_path / "bad.npz")


def eval_return(learner: DDPG, episodes: int = 5) -> float:
    env = gym.make("Pendulum-v1")
    total = 0.0
    for i in range(episodes):
        obs, _ = env.reset(seed=500 + i)
        done = False
        while not done:
            obs, r, term, trunc, _ = env.step(learner.predict(obs, deterministic=True)[0])
            total, done = total + float(r), term or trunc
    return total / episodes


@pytest.mark.slow
def test_a_short_learn_on_pendulum_v1_improves_over_the_initial_policy():
    """Seed 0, 32-32 nets, batch 64, 3000 steps: the deterministic return rose from −1549 to −591 when written."""
    torch.set_num_threads(1)
    env = gym.make("Pendulum-v1")
    learner = DDPG(env, seed=0, hidden=(32, 32), batch_size=64, learning_starts=500)
    before = eval_return(learner)
    learner.learn(env, total_steps=3000)
    after = eval_return(learner)
    assert after > before + 300, (before, after)


@pytest.mark.parametrize("field, value, match", [
    ("learning_rate", 0.0, "learning_rate = 0.0: must be a finite real number > 0"),
    ("learning_rate", "1e-3", "DDPGConfig: learning_rate = '1e-3': must be a finite real number \\(got str\\)"),
    ("learning_rate", float("inf"), "DDPGConfig: learning_rate = inf: must be a finite real number$"),
    ("buffer_size", 0, "buffer_size = .*: must be an integer ≥ 1"),
    ("buffer_size", 1000.0, "DDPGConfig: buffer_size = 1000.0: must be an integer \\(got float\\)"),
    ("learning_starts", -1, "learning_starts = .*: must be an integer ≥ 0"),
    ("learning_starts", True, "DDPGConfig: learning_starts = True: must be an integer \\(got bool\\)"),
    ("batch_size", 0, "batch_size = .*: must be an integer ≥ 1"),
    ("tau", 0.0, r"tau = 0.0: must be a finite real number in \(0, 1\]"),
    ("tau", 1.5, r"tau = 1.5: must be a finite real number in \(0, 1\]"),
    ("gamma", 1.01, r"gamma = 1.01: must be a finite real number in \(0, 1\]"),
    ("gamma", float("nan"), r"DDPGConfig: gamma = nan: must be a finite real number$"),
    ("noise", "gaussian", "noise must be one of"),
    ("noise_sigma", -0.1, "noise_sigma = -0.1: must be a finite real number ≥ 0"),
    ("noise_sigma", float("inf"), "DDPGConfig: noise_sigma = inf: must be a finite real number$"),
    ("ou_theta", 0, "ou_theta = 0.0: must be a finite real number > 0"),
    ("ou_dt", -1.0, "ou_dt = -1.0: must be a finite real number > 0"),
    ("hidden", (), "hidden must be a non-empty sequence"),
    ("hidden", "64", "hidden must be a non-empty sequence"),
    ("hidden", (64, 0), "hidden sizes = .*: must be an integer ≥ 1"),
])
def test_bad_config_raises_naming_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        DDPGConfig(**{field: value})
    with pytest.raises(ValueError, match=match):
        DDPG(Drift(), **{field: value})


def test_bad_arguments_raise():
    env = Drift()
    learner = small(env)
    with pytest.raises(TypeError, match="unexpected keywords"):
        DDPG(env, lr=1e-3)
    with pytest.raises(TypeError, match="config must be a DDPGConfig"):
        DDPG(env, config={"tau": 0.1})
    with pytest.raises(ValueError, match="Box action space"):
        DDPG(PendulumEnv())                                      # discrete torques
    with pytest.raises(ValueError, match="Box action space with finite bounds"):
        bad = Drift()
        bad.action_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        DDPG(bad)
    with pytest.raises(ValueError, match="cannot be masked"):
        learner.predict(np.zeros(3), action_masks=np.ones(2, bool), deterministic=True)
    with pytest.raises(ValueError, match=r"obs must have shape \(3,\)"):
        learner.predict(np.zeros(4), deterministic=True)
    with pytest.raises(ValueError, match="obs must be finite"):
        learner.predict(np.array([0.0, np.nan, 1.0]), deterministic=True)
    with pytest.raises(ValueError, match=r"unit-box action must lie in \[-1, 1\]"):
        learner.to_env(np.array([1.5, 0.0]))
    with pytest.raises(ValueError, match="this DDPG was built for"):
        learner.learn(PendulumEnv(continuous=True), total_steps=5)
    with pytest.raises(ValueError, match="this DDPG was built for"):
        wider = Drift()
        wider.action_space = gym.spaces.Box(LOW, 2 * HIGH, dtype=np.float32)
        learner.learn(wider, total_steps=5)
    with pytest.raises(ValueError, match="seed = .*: must be an integer ≥ 0"):
        DDPG(env, seed=-1)
