"""Option-critic: gradient theorems against finite differences, hand-computed updates, floors, learning."""

from __future__ import annotations

import copy
import os
import subprocess
import sys

import gymnasium as gym
import networkx as nx
import numpy as np
import pytest
import torch

from options.core.checkpoint import CheckpointError
from options.critic import (
    ModelSampler, OptionCriticConfig, TabularOptionCritic, TorchOptionCritic, WorldError, boltzmann,
    exact_objective, exact_option_values, mean_floor, policy_gradient_theorem, sigmoid,
    termination_gradient_theorem,
)
from options.models import TabularMDP, min_expected_steps
from tests.conftest import ArrivalEnv
from worlds.grid import GridWorld
from worlds.layout import Layout
from worlds.layouts import FOUR_ROOMS, G1


# ---------------------------------------------------------------- a tiny MDP with a terminal state
def tiny_problem(seed: int = 0):
    rng = np.random.default_rng(seed)
    n, A, m = 5, 3, 2
    P = rng.random((n, A, n)) ** 3
    P /= P.sum(axis=2, keepdims=True)
    terminal = np.zeros(n, bool)
    terminal[4] = True
    P[4] = 0.0
    P[4, :, 4] = 1.0
    R = rng.normal(size=(n, A))
    R[4] = 0.0
    mdp = TabularMDP(P, R, terminal)
    theta = rng.normal(size=(n, m, A))
    vartheta = rng.normal(size=(n, m))
    pi_omega = boltzmann(rng.normal(size=(n, m)), 1.0)
    d0 = np.array([0.4, 0.3, 0.2, 0.1, 0.0])
    return mdp, theta, vartheta, pi_omega, d0


def finite_difference(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        xp, xm = x.copy(), x.copy()
        xp[idx] += h
        xm[idx] -= h
        g[idx] = (f(xp) - f(xm)) / (2 * h)
    return g


GAMMA, TEMP = 0.9, 0.7


def test_exact_values_solve_the_option_bellman_equations():
    mdp, theta, vartheta, pi_omega, _ = tiny_problem()
    pi, beta = boltzmann(theta, TEMP), sigmoid(vartheta)
    vals = exact_option_values(mdp, GAMMA, pi, beta, pi_omega)
    # Independent truth: iterate the four equations of the module docstring to their fixed point.
    q = np.zeros_like(pi_omega)
    cont = (~mdp.terminal).astype(float)
    for _ in range(2000):
        v = (pi_omega * q).sum(axis=1)
        u = ((1 - beta) * q + beta * v[:, None]) * cont[:, None]
        q_u = mdp.R[:, None, :] + GAMMA * np.einsum("sat,tw->swa", mdp.P, u)
        q = (pi * q_u).sum(axis=2) * cont[:, None]
    np.testing.assert_allclose(vals.q_omega, q, atol=1e-10)
    np.testing.assert_allclose(vals.q_u[~mdp.terminal], q_u[~mdp.terminal], atol=1e-10)
    np.testing.assert_allclose(vals.v, (pi_omega * q).sum(axis=1), atol=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_intra_option_policy_gradient_theorem_matches_finite_differences(seed):
    mdp, theta, vartheta, pi_omega, d0 = tiny_problem(seed)
    fd = finite_difference(lambda th: exact_objective(mdp, GAMMA, th, vartheta, pi_omega, TEMP, d0), theta)
    thm = policy_gradient_theorem(mdp, GAMMA, theta, vartheta, pi_omega, TEMP, d0)
    assert np.abs(fd).max() > 1e-3  # the check is not vacuous
    np.testing.assert_allclose(thm, fd, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_termination_gradient_theorem_matches_finite_differences(seed):
    mdp, theta, vartheta, pi_omega, d0 = tiny_problem(seed)
    fd = finite_difference(lambda vt: exact_objective(mdp, GAMMA, theta, vt, pi_omega, TEMP, d0), vartheta)
    thm = termination_gradient_theorem(mdp, GAMMA, theta, vartheta, pi_omega, TEMP, d0)
    assert np.abs(fd).max() > 1e-3
    np.testing.assert_allclose(thm, fd, rtol=1e-5, atol=1e-8)


# ---------------------------------------------------------------- the learner's updates by hand
def chain_env(gamma_target_reward: float = 1.0) -> ArrivalEnv:
    """0 → 1 → 2 (terminal, reward on arrival) whatever the action."""
    P = np.zeros((3, 2, 3))
    P[0, :, 1] = P[1, :, 2] = P[2, :, 2] = 1.0
    arrival = np.array([0.0, 0.0, gamma_target_reward])
    return ArrivalEnv(P, arrival, np.array([False, False, True]), start=0)


@pytest.mark.parametrize("v_omega, epsilon, xi", [("max", 0.0, 0.0), ("max", 0.0, 0.1), ("policy", 0.5, 0.05)])
def test_first_updates_match_the_equations_by_hand(v_omega, epsilon, xi):
    gamma = 0.9
    env = chain_env()
    oc = TabularOptionCritic(env, n_options=2, gamma=gamma, epsilon=epsilon, temperature=1.0,
                             baseline=False, v_omega=v_omega, termination_reg=xi, seed=0)
    q0, q1 = [1.0, 0.0], [0.2, 0.6]
    oc.q_omega[0], oc.q_omega[1] = q0, q1   # option 0 is greedy in state 0
    assert oc.learn(env, total_episodes=1) is oc
    (stats,) = oc.episode_stats
    assert stats["steps"] == 2 and stats["success"] and not stats["truncated"]
    assert stats["decisions"] == 1 + stats["switches"] and stats["return"] == pytest.approx(gamma)
    (o,) = np.flatnonzero(oc.q_u[0].sum(axis=1))
    (a0,) = np.flatnonzero(oc.q_u[0, o])
    # Step 1 (s=0, ω → s′=1, r=0): g = γ[(1−β)Q_Ω(1,ω) + β max Q_Ω(1)] with β = σ(0) = 1/2.
    g = gamma * (0.5 * q1[o] + 0.5 * max(q1))
    assert oc.q_u[0, o, a0] == pytest.approx(0.5 * g)
    assert oc.q_omega[0, o] == pytest.approx(q0[o] + 0.5 * (g - q0[o]))
    np.testing.assert_allclose(oc.theta[0, o], 0.25 * (0.5 * g) * (np.eye(2)[a0] - 0.5))
    # Termination at s′ = 1 for ω: ϑ −= α_ϑ β(1−β) (Q_Ω(1,ω) − V_Ω(1) + ξ).
    v = max(q1) if v_omega == "max" else (1 - epsilon) * max(q1) + epsilon * np.mean(q1)
    assert oc.vartheta[1, o] == pytest.approx(-0.25 * 0.25 * (q1[o] - v + xi))
    # Step 2 ends in the terminal state: g = r = 1 and no other termination update.
    others = np.delete(oc.vartheta.reshape(-1), 2 + o)
    assert np.all(others == 0.0)
    w = int(np.flatnonzero(oc.q_u[1].sum(axis=1))[0])
    (a1,) = np.flatnonzero(oc.q_u[1, w])
    assert oc.q_u[1, w, a1] == pytest.approx(0.5)


def test_baseline_subtracts_q_omega_from_the_policy_feedback():
    P = np.zeros((2, 3, 2))
    P[:, :, 1] = 1.0
    env = ArrivalEnv(P, np.array([0.0, 1.0]), np.array([False, True]), start=0)
    oc = TabularOptionCritic(env, n_options=1, epsilon=0.0, baseline=True, seed=1)
    oc.learn(env, total_episodes=1)
    # Q_U(0,0,a) and Q_Ω(0,0) both move from 0 to 0.5: the advantage is 0 and θ stays put.
    assert oc.q_omega[0, 0] == pytest.approx(0.5) and oc.q_u[0, 0].max() == pytest.approx(0.5)
    assert np.all(oc.theta == 0.0)
    plain = TabularOptionCritic(env, n_options=1, epsilon=0.0, baseline=False, seed=1)
    plain.learn(env, total_episodes=1)
    a = int(np.argmax(plain.q_u[0, 0]))
    np.testing.assert_allclose(plain.theta[0, 0], 0.25 * 0.5 * (np.eye(3)[a] - 1 / 3))


# ---------------------------------------------------------------- model, floors
def test_sampler_reproduces_the_grid_model_and_rewards():
    env = GridWorld(start=None, goal=G1)
    smp = ModelSampler.from_env(env)
    np.testing.assert_allclose(smp.probabilities(), env.P, atol=1e-15)
    R = np.zeros_like(env.R)
    for s in range(env.n_cells):
        for a in range(4):
            probs = np.diff(np.concatenate([[0.0], np.minimum(smp.cdf[s][a], 1.0)]))
            R[s, a] = probs @ np.array(smp.reward[s][a])
    ok = ~env.terminal
    np.testing.assert_allclose(R[ok], env.R[ok], atol=1e-15)
    assert smp.starts == [s for s in range(env.n_cells) if s != env.goal]


def test_floor_with_deterministic_moves_is_the_shortest_path_length():
    env = GridWorld(start=None, goal=G1, slip=0.0)
    T = min_expected_steps(TabularMDP.from_env(env))
    lengths = nx.single_source_shortest_path_length(FOUR_ROOMS.graph, G1)
    truth = np.array([lengths[c] for c in FOUR_ROOMS.cells], float)
    np.testing.assert_allclose(T, truth, atol=1e-9)


def test_floor_satisfies_bellman_optimality_and_its_policy_evaluation():
    env = GridWorld(start=None, goal=G1)
    T = min_expected_steps(TabularMDP.from_env(env))
    ok = ~env.terminal
    q = 1.0 + env.P @ T                                   # [s, a]
    np.testing.assert_allclose(T[ok], q[ok].min(axis=1), atol=1e-8)
    greedy = q.argmin(axis=1)
    P_pi = env.P[np.arange(env.n_cells), greedy][np.ix_(ok, ok)]
    T_pi = np.linalg.solve(np.eye(ok.sum()) - P_pi, np.ones(ok.sum()))
    np.testing.assert_allclose(T[ok], T_pi, atol=1e-8)
    # The optimal floor is ≈ 15.0 for the original goal with these dynamics.
    assert mean_floor(env) == pytest.approx(15.0, abs=0.05)


# ---------------------------------------------------------------- learning, determinism, persistence
def test_learns_the_four_rooms():
    env = GridWorld(start=None, goal=G1)
    oc = TabularOptionCritic(env, n_options=4, seed=3)
    steps = np.array([h["steps"] for h in oc.learn(env, total_episodes=400).episode_stats])
    floor = mean_floor(GridWorld(start=None, goal=G1))
    assert steps[:50].mean() > 4 * floor
    assert steps[300:].mean() < 0.25 * steps[:50].mean()


SCRIPT = """
import numpy as np
from worlds.grid import GridWorld
from options.critic import TabularOptionCritic
env = GridWorld(start=None)
oc = TabularOptionCritic(env, n_options=4, seed=11)
h = oc.learn(env, total_episodes=60).episode_stats
print([x["steps"] for x in h], oc.q_u.sum().hex(), oc.theta.sum().hex(), oc.vartheta.sum().hex())
"""


def test_same_seed_same_numbers_in_new_processes_whatever_the_hash_seed():
    outs = []
    for hash_seed in ("0", "4242"):
        env = dict(os.environ, PYTHONHASHSEED=hash_seed)
        outs.append(subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                                   check=True, cwd=os.path.dirname(os.path.dirname(__file__))).stdout)
    assert outs[0] == outs[1] and len(outs[0]) > 50
    env = GridWorld(start=None)
    other = TabularOptionCritic(env, n_options=4, seed=12)
    assert str([x["steps"] for x in other.learn(env, total_episodes=60).episode_stats]) not in outs[0]


def test_save_load_round_trip(tmp_path):
    env = GridWorld(start=None, goal=G1)
    oc = TabularOptionCritic(env, n_options=3, seed=5, baseline=True)
    oc.learn(env, total_episodes=30)
    path = oc.save(tmp_path / "oc")
    back = TabularOptionCritic.load(path, env=env)
    for name in ("q_u", "q_omega", "theta", "vartheta"):
        np.testing.assert_array_equal(getattr(back, name), getattr(oc, name))
    assert back.config == oc.config and back.num_episodes == 30 and back.num_timesteps == oc.num_timesteps
    assert back.episode_stats == oc.episode_stats
    for s in range(env.n_cells):
        for o in (None, 0, 2):
            assert back.predict(s, state=o, deterministic=True) == oc.predict(s, state=o, deterministic=True)
    with pytest.raises(CheckpointError, match="option_critic_tabular"):
        TorchOptionCritic.load(path, env=ContinuousChain())
    small = Layout.from_string("#####\n#   #\n#####")
    with pytest.raises(CheckpointError, match="not of shape"):
        TabularOptionCritic.load(path, env=GridWorld(layout=small, start=None, goal=(1, 3)))
    with pytest.raises(TypeError, match="env"):
        TabularOptionCritic.load(path)


def test_predict_keeps_the_running_option_unless_it_terminates():
    env = GridWorld(start=None, goal=G1)
    oc = TabularOptionCritic(env, n_options=3, seed=0)
    oc.q_omega[:, 2] = 1.0
    oc.vartheta[:, 0] = -50.0   # option 0 never ends
    oc.vartheta[:, 1] = 50.0    # option 1 always ends
    assert all(oc.predict(s, deterministic=False, state=0)[1] == 0 for s in range(20))
    assert all(oc.predict(s, state=1, deterministic=True)[1] == 2 for s in range(20))
    assert oc.predict(5, state=0, episode_start=True, deterministic=True)[1] == 2
    oc.theta[7, 0] = [0.0, 0.0, 0.0, 1.0]
    assert oc.predict(7, state=0, deterministic=True) == (3, 0)


def test_bad_input_raises_specific_errors():
    env = GridWorld(start=None)
    for kw, word in [({"n_options": 0}, "n_options"), ({"temperature": 0.0}, "temperature"),
                     ({"epsilon": 1.5}, "epsilon"), ({"lr_critic": -1.0}, "lr_critic"),
                     ({"gamma": 1.1}, "gamma"), ({"v_omega": "mean"}, "v_omega"), ({"max_steps": 0}, "max_steps")]:
        with pytest.raises(ValueError, match=word):
            OptionCriticConfig(**kw)
    with pytest.raises(WorldError, match="no 'P' table"):
        TabularOptionCritic(gym.make("CartPole-v1"))
    oc = TabularOptionCritic(env, seed=0)
    small = Layout.from_string("#####\n#   #\n#####")
    with pytest.raises(WorldError, match="3 states"):
        oc.set_env(GridWorld(layout=small, start=None, goal=(1, 3)))
    with pytest.raises(ValueError, match="observation"):
        oc.predict(104, deterministic=True)
    with pytest.raises(ValueError, match="running option"):
        oc.predict(0, state=4, deterministic=True)
    with pytest.raises(ValueError, match="total_episodes"):
        oc.learn(env, total_episodes=-1)
    with pytest.raises(ValueError, match="total_steps or total_episodes"):
        oc.learn(env)
    with pytest.raises(WorldError, match="3 states"):
        oc.learn(GridWorld(layout=small, start=None, goal=(1, 3)), total_episodes=1)
    assert oc.num_episodes == 0


def stop_after(n: int):
    """A callback returning False on the n-th episode, and None or 0 (which must not stop) before."""
    seen = []

    def callback(stats):
        seen.append(stats)
        return False if len(seen) == n else (None if len(seen) % 2 else 0)
    return callback, seen


@pytest.mark.parametrize("learner", ["tabular", "torch"])
def test_callback_returning_false_stops_after_exactly_that_episode(learner):
    if learner == "tabular":
        env = GridWorld(start=None)
        oc = TabularOptionCritic(env, seed=0)
    else:
        env = ContinuousChain()
        oc = TorchOptionCritic(env, hidden=(8,), max_steps=30, seed=0)
    callback, seen = stop_after(4)
    oc.learn(env, total_episodes=50, callback=callback)
    assert len(seen) == 4 and oc.num_episodes == 4 and seen == oc.episode_stats
    assert oc.num_timesteps == sum(s["steps"] for s in seen)
    oc.learn(env, total_episodes=3, callback=lambda stats: None)   # None does not stop
    assert oc.num_episodes == 7


@pytest.mark.parametrize("learner", ["tabular", "torch"])
def test_step_budget_is_exact_and_cuts_the_last_episode(learner):
    if learner == "tabular":
        env = GridWorld(start=None)
        oc = TabularOptionCritic(env, max_steps=40, seed=1)
        budget = 1234
    else:
        env = ContinuousChain()
        oc = TorchOptionCritic(env, hidden=(8,), max_steps=40, seed=1)
        budget = 97
    oc.learn(env, total_steps=budget)
    stats = oc.episode_stats
    assert oc.num_timesteps == budget == sum(s["steps"] for s in stats)
    assert stats[-1]["truncated"] and not stats[-1]["success"] and stats[-1]["steps"] < 40
    for s in stats[:-1]:   # an episode ends by success or by max_steps, never both
        assert s["success"] != s["truncated"] and (s["success"] or s["steps"] == 40)
        assert s["decisions"] == 1 + s["switches"]
    oc.learn(env, total_steps=10, total_episodes=100)   # the tighter budget wins
    assert oc.num_timesteps == budget + 10


def test_masked_policy_is_the_renormalised_boltzmann():
    theta = np.random.default_rng(0).normal(size=(3, 5))
    mask = np.array([True, False, True, True, False])
    p = boltzmann(theta, 0.3)
    masked = boltzmann(theta, 0.3, mask)
    np.testing.assert_allclose(masked, p * mask / (p * mask).sum(axis=-1, keepdims=True), rtol=1e-12)


@pytest.mark.parametrize("learner", ["tabular", "torch"])
def test_predict_respects_the_action_mask(learner):
    if learner == "tabular":
        oc = TabularOptionCritic(GridWorld(start=None), n_options=2, seed=0)
        oc.theta[7, 0] = [0.0, 0.5, 0.2, 3.0]
        obs, n_actions = 7, 4
    else:
        oc = TorchOptionCritic(ContinuousChain(), n_options=2, hidden=(8,), seed=0)
        obs, n_actions = [0.3], 2
    free, _ = oc.predict(obs, state=0, deterministic=True)
    mask = np.ones(n_actions, bool)
    mask[free] = False
    a, o = oc.predict(obs, action_masks=mask, state=0, deterministic=True)
    assert o == 0 and a != free and mask[a]
    if learner == "tabular":
        assert a == 1     # the most probable allowed action
    drawn = {oc.predict(obs, action_masks=mask, deterministic=False, state=0)[0] for _ in range(300)}
    assert drawn <= set(np.flatnonzero(mask)) and (learner == "torch" or len(drawn) == 3)
    only = np.eye(n_actions, dtype=bool)[free]
    assert all(oc.predict(obs, action_masks=only, deterministic=False)[0] == free for _ in range(50))
    with pytest.raises(ValueError, match="allows no action"):
        oc.predict(obs, action_masks=np.zeros(n_actions, bool), deterministic=True)
    with pytest.raises(ValueError, match="shape"):
        oc.predict(obs, action_masks=np.ones(n_actions + 1, bool), deterministic=True)


def test_tabular_save_load_continues_learning_identically(tmp_path):
    env = GridWorld(start=None, goal=G1)
    oc = TabularOptionCritic(env, n_options=3, seed=8)
    oc.learn(env, total_episodes=25)
    snapshot = copy.deepcopy(env)
    back = TabularOptionCritic.load(oc.save(tmp_path / "oc"), env=snapshot)
    oc.learn(env, total_episodes=25)
    back.learn(snapshot, total_episodes=25)
    assert back.episode_stats == oc.episode_stats and len(oc.episode_stats) == 50
    for name in ("q_u", "q_omega", "theta", "vartheta"):
        np.testing.assert_array_equal(getattr(back, name), getattr(oc, name))
    assert [back.predict(s, deterministic=False) for s in range(30)] == \
        [oc.predict(s, deterministic=False) for s in range(30)]


# ---------------------------------------------------------------- torch option-critic
class ContinuousChain(gym.Env):
    """x ∈ [0, 1]; action 1 moves +0.1, action 0 moves −0.1 (clipped at 0), small noise; +1 on reaching x ≥ 1."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-1.0, 2.0, (1,), np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.x = 0.0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = 0.0
        return np.array([self.x], np.float32), {}

    def step(self, a):
        self.x = max(0.0, self.x + (0.1 if a == 1 else -0.1) + 0.01 * float(self.np_random.normal()))
        done = self.x >= 0.95
        return np.array([self.x], np.float32), float(done), done, False, {}


def run_steps(oc, env, deterministic, episodes=5, limit=200) -> float:
    total = 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=1000 + ep)
        option, t = None, 0
        while True:
            a, option = oc.predict(obs, deterministic=deterministic, state=option)
            obs, _, term, _, _ = env.step(a)
            t += 1
            if term or t >= limit:
                break
        total += t
    return total / episodes


def test_torch_option_critic_learns_a_continuous_chain(tmp_path):
    env = ContinuousChain()
    oc = TorchOptionCritic(env, n_options=2, hidden=(32,), lr=3e-3, max_steps=200, seed=0)
    before = run_steps(oc, env, deterministic=False, episodes=20)
    hist = oc.learn(env, total_episodes=40).episode_stats
    after = run_steps(oc, env, deterministic=True)
    assert before >= 25           # the untrained policy is a random walk
    assert after <= 15            # 10 moves are optimal
    assert np.mean([h["steps"] for h in hist[-10:]]) < np.mean([h["steps"] for h in hist[:5]])
    path = oc.save(tmp_path / "toc")
    back = TorchOptionCritic.load(path, env=env)
    for x in np.linspace(0, 1, 11):
        for o in (None, 0, 1):
            assert back.predict([x], state=o, deterministic=True) == oc.predict([x], state=o, deterministic=True)


def test_torch_save_load_continues_learning_identically(tmp_path):
    env = ContinuousChain()
    oc = TorchOptionCritic(env, n_options=2, hidden=(16,), lr=3e-3, max_steps=60, seed=2)
    oc.learn(env, total_episodes=3)
    snapshot = copy.deepcopy(env)
    back = TorchOptionCritic.load(oc.save(tmp_path / "toc"), env=snapshot)
    assert back.optimizer.state_dict()["state"][0]["step"] == oc.optimizer.state_dict()["state"][0]["step"] > 0
    oc.learn(env, total_steps=150)
    back.learn(snapshot, total_steps=150)
    assert back.episode_stats == oc.episode_stats and oc.num_timesteps == back.num_timesteps
    for p, q in zip(oc.net.parameters(), back.net.parameters(), strict=True):
        assert torch.equal(p, q)
    assert [back.predict([x], deterministic=False) for x in np.linspace(0, 1, 20)] == \
        [oc.predict([x], deterministic=False) for x in np.linspace(0, 1, 20)]


def test_torch_option_critic_same_seed_same_numbers_and_errors():
    def steps() -> list[int]:
        env = ContinuousChain()
        oc = TorchOptionCritic(env, hidden=(8,), max_steps=50, seed=4)
        return [h["steps"] for h in oc.learn(env, total_episodes=3).episode_stats]

    runs = [steps() for _ in range(2)]
    assert runs[0] == runs[1]
    with pytest.raises(ValueError, match="observation size"):
        TorchOptionCritic(ContinuousChain()).learn(gym.make("CartPole-v1"), total_episodes=1)
    with pytest.raises(ValueError, match="Discrete"):
        TorchOptionCritic(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="lr"):
        TorchOptionCritic(ContinuousChain(), lr=0.0)
    with pytest.raises(ValueError, match="non-finite"):
        TorchOptionCritic(ContinuousChain()).predict([np.nan], deterministic=True)


# ---------------------------------------------------------------- move rules of the option-critic literature
def rule_by_hand(layout: Layout, goal, dynamics: str, fail: float = 1 / 3) -> np.ndarray:
    """``P[s, a, s′]`` written from the rules' prose, cell by cell (independent of worlds.grid_model)."""
    cells, index = layout.cells, {c: i for i, c in enumerate(layout.cells)}
    moves = [(-1, 0), (1, 0), (0, -1), (0, 1)]

    def go(c, m):
        to = (c[0] + m[0], c[1] + m[1])
        return to if to in index else c

    def empty_around(c):
        return [go(c, m) for m in moves if go(c, m) != c]

    n = len(cells)
    P = np.zeros((n, 4, n))
    for s, c in enumerate(cells):
        for a, m in enumerate(moves):
            if c == goal:
                P[s, a, s] = 1.0
            elif dynamics == "bacon2017":        # fail: a random empty adjacent cell
                P[s, a, index[go(c, m)]] += 1 - fail
                for d in empty_around(c):
                    P[s, a, index[d]] += fail / len(empty_around(c))
            else:                                # published code: blocked does nothing, else maybe an extra move
                mid = go(c, m)
                if mid == c:
                    P[s, a, s] = 1.0
                    continue
                P[s, a, index[mid]] += 1 - fail
                for d in empty_around(mid):
                    P[s, a, index[d]] += fail / len(empty_around(mid))
    return P


@pytest.mark.parametrize("dynamics, floor", [("sutton1999", 15.01), ("bacon2017", 12.06), ("published_code", 8.39)])
def test_each_move_rule_gives_its_published_optimal_floor(dynamics, floor):
    env = GridWorld(start=None, goal=G1, dynamics=dynamics)
    assert round(mean_floor(env), 2) == floor
    if dynamics != "sutton1999":
        np.testing.assert_allclose(env.P, rule_by_hand(FOUR_ROOMS, G1, dynamics), atol=1e-15)
    np.testing.assert_allclose(env.P_sparse.toarray().reshape(env.P.shape), env.P, atol=1e-15)
    arrive = np.where(env.terminal, 1.0, 0.0)
    np.testing.assert_allclose(env.R[~env.terminal], (env.P @ arrive)[~env.terminal], atol=1e-15)
    # The floor is the exact solution of T = 1 + P_greedy T (linear solve of the greedy policy).
    T = min_expected_steps(TabularMDP.from_env(env))
    ok = ~env.terminal
    greedy = (1.0 + env.P @ T).argmin(axis=1)
    P_pi = env.P[np.arange(env.n_cells), greedy][np.ix_(ok, ok)]
    T_pi = np.linalg.solve(np.eye(ok.sum()) - P_pi, np.ones(ok.sum()))
    assert T_pi.mean() == pytest.approx(floor, abs=0.005)


def test_default_move_rule_keeps_the_existing_model_bit_for_bit():
    plain, named = GridWorld(start=None, goal=G1), GridWorld(start=None, goal=G1, dynamics="sutton1999")
    np.testing.assert_array_equal(plain.P, named.P)
    np.testing.assert_array_equal(plain.R, named.R)
    plain.reset(seed=3), named.reset(seed=3)
    assert [plain.step(k % 4) for k in range(200)] == [named.step(k % 4) for k in range(200)]


@pytest.mark.parametrize("dynamics", ["bacon2017", "published_code"])
def test_stepping_draws_the_exact_model_and_repeats_with_the_seed(dynamics):
    env = GridWorld(start=None, goal=G1, dynamics=dynamics, max_episode_steps=1)
    env.reset(seed=0)
    n = 20000
    for s in (0, 30, 61):   # a corner, a room cell, next to the goal
        counts = np.bincount([env.reset(options={"start": s}) and env.step(3)[0] for _ in range(n)],
                             minlength=env.n_cells)
        p = env.P[s, 3]
        assert np.all(np.abs(counts / n - p) <= 5 * np.sqrt(p * (1 - p) / n) + 1e-12)
    runs = []
    for _ in range(2):
        env = GridWorld(start=None, goal=G1, dynamics=dynamics)
        env.reset(seed=9)
        runs.append([env.step(k % 4) for k in range(300)])
    assert runs[0] == runs[1]
    with pytest.raises(ValueError, match="action"):
        env.step(-1)


def test_bad_move_rule_and_deliberation_cost_raise():
    with pytest.raises(ValueError, match="dynamics"):
        GridWorld(dynamics="bacon")
    for value in (-0.01, float("nan"), True, "0.1"):
        with pytest.raises(ValueError, match="deliberation_cost"):
            OptionCriticConfig(deliberation_cost=value)
        with pytest.raises(ValueError, match="deliberation_cost"):
            TorchOptionCritic(ContinuousChain(), deliberation_cost=value)
    mdp, theta, vartheta, pi_omega, d0 = tiny_problem()
    with pytest.raises(ValueError, match="deliberation_cost"):
        exact_objective(mdp, GAMMA, theta, vartheta, pi_omega, TEMP, d0, deliberation_cost=-1.0)


# ---------------------------------------------------------------- deliberation cost (Harb et al. 2018)
ETA = 0.3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gradient_theorems_with_a_deliberation_cost_match_finite_differences(seed):
    mdp, theta, vartheta, pi_omega, d0 = tiny_problem(seed)
    fd = finite_difference(lambda vt: exact_objective(mdp, GAMMA, theta, vt, pi_omega, TEMP, d0, ETA), vartheta)
    thm = termination_gradient_theorem(mdp, GAMMA, theta, vartheta, pi_omega, TEMP, d0, ETA)
    np.testing.assert_allclose(thm, fd, rtol=1e-5, atol=1e-8)
    plain = termination_gradient_theorem(mdp, GAMMA, theta, vartheta, pi_omega, TEMP, d0)
    assert np.abs(thm - plain).max() > 1e-3          # the cost changes the gradient
    fd = finite_difference(lambda th: exact_objective(mdp, GAMMA, th, vartheta, pi_omega, TEMP, d0, ETA), theta)
    np.testing.assert_allclose(policy_gradient_theorem(mdp, GAMMA, theta, vartheta, pi_omega, TEMP, d0, ETA), fd,
                               rtol=1e-5, atol=1e-8)


def test_objective_with_a_deliberation_cost_is_the_simulated_return_less_the_switching_costs():
    """Monte Carlo of the option chain with a cost η on every termination (the first choice is free)."""
    mdp, theta, vartheta, pi_omega, d0 = tiny_problem(1)
    pi, beta = boltzmann(theta, TEMP), sigmoid(vartheta)
    rng = np.random.default_rng(0)
    N, horizon = 20000, 150
    s = rng.choice(5, size=N, p=d0)
    w = (rng.random(N)[:, None] > np.cumsum(pi_omega[s], axis=1)).sum(axis=1)
    ret, cost, disc, alive = np.zeros(N), np.zeros(N), np.ones(N), np.ones(N, bool)
    for _ in range(horizon):
        a = (rng.random(N)[:, None] > np.cumsum(pi[s, w], axis=1)).sum(axis=1)
        ret += alive * disc * mdp.R[s, a]
        s = (rng.random(N)[:, None] > np.cumsum(mdp.P[s, a], axis=1)).sum(axis=1)
        disc = disc * GAMMA
        alive &= ~mdp.terminal[s]
        ends = alive & (rng.random(N) < beta[s, w])
        cost += ends * disc
        fresh = (rng.random(N)[:, None] > np.cumsum(pi_omega[s], axis=1)).sum(axis=1)
        w = np.where(ends, fresh, w)
    for eta in (0.0, ETA):
        total = ret - eta * cost
        se = total.std() / np.sqrt(N)
        assert abs(total.mean() - exact_objective(mdp, GAMMA, theta, vartheta, pi_omega, TEMP, d0, eta)) < 4 * se
    assert ETA * cost.mean() > 20 * cost.std() / np.sqrt(N)    # the cost term is resolved, not noise


def test_first_updates_with_a_deliberation_cost_match_the_equations_by_hand():
    gamma, eta, xi = 0.9, 0.2, 0.05
    env = chain_env()
    oc = TabularOptionCritic(env, n_options=2, gamma=gamma, epsilon=0.0, temperature=1.0, baseline=False,
                             termination_reg=xi, deliberation_cost=eta, seed=0)
    q0, q1 = [1.0, 0.0], [0.2, 0.6]
    oc.q_omega[0], oc.q_omega[1] = q0, q1
    oc.learn(env, total_episodes=1)
    (o,) = np.flatnonzero(oc.q_u[0].sum(axis=1))
    (a0,) = np.flatnonzero(oc.q_u[0, o])
    # g = γ[(1−β)Q_Ω(1,ω) + β(max Q_Ω(1) − η)], then ϑ −= α_ϑ β(1−β)(Q_Ω(1,ω) − V_Ω(1) + ξ + η).
    g = gamma * (0.5 * q1[o] + 0.5 * (max(q1) - eta))
    assert oc.q_u[0, o, a0] == pytest.approx(0.5 * g)
    assert oc.q_omega[0, o] == pytest.approx(q0[o] + 0.5 * (g - q0[o]))
    assert oc.vartheta[1, o] == pytest.approx(-0.25 * 0.25 * (q1[o] - max(q1) + xi + eta))


def mean_duration(oc, env, episodes: int) -> float:
    hist = oc.learn(env, total_episodes=episodes).episode_stats[-episodes // 3:]
    return sum(h["steps"] for h in hist) / sum(h["decisions"] for h in hist)


def test_a_larger_deliberation_cost_gives_longer_options_on_a_fixed_seed_set():
    env = GridWorld(start=None, goal=G1, dynamics="bacon2017")
    durations = [np.mean([mean_duration(TabularOptionCritic(env, n_options=4, deliberation_cost=eta, seed=seed),
                                        env, 300) for seed in range(5)]) for eta in (0.0, 0.02, 0.1)]
    assert durations[0] < durations[1] < durations[2]
    assert durations[2] > 1.1 * durations[0]


def test_torch_deliberation_cost_enters_the_critic_target_and_the_termination_advantage():
    """One update with plain SGD (step 1): the parameter change is minus the gradient of the documented losses."""
    gamma, xi, eta = 0.9, 0.05, 0.3
    env = ContinuousChain()
    oc = TorchOptionCritic(env, n_options=3, hidden=(8,), gamma=gamma, termination_reg=xi, deliberation_cost=eta,
                           seed=3)
    oc.optimizer = torch.optim.SGD(oc.net.parameters(), lr=1.0)
    before = copy.deepcopy(oc.net)
    oc.learn(env, total_steps=1)
    with torch.no_grad():
        q, _, _ = before(torch.zeros(1))
        q2, beta2, _ = before(torch.tensor([env.x], dtype=torch.float32))
        d_term = oc.net.term.bias - before.term.bias
        d_q = oc.net.q.bias - before.q.bias
    (o,) = np.flatnonzero(d_term.numpy())                    # only the running option's termination moves
    b = float(beta2[o])
    adv = float(q2[o] - q2.max()) + xi + eta                   # A(s′, ω) + ξ + η
    assert float(d_term[o]) == pytest.approx(-b * (1 - b) * adv, rel=1e-4)
    g = gamma * ((1 - b) * float(q2[o]) + b * (float(q2.max()) - eta))   # r = 0, s′ not terminal
    assert float(d_q[o]) == pytest.approx(g - float(q[o]), rel=1e-4)
    assert np.count_nonzero(d_q.numpy()) == 1


def test_experiment_defaults_to_the_papers_moves_and_writes_the_duration_study(tmp_path):
    import json

    from skillworks.experiments.option_critic import TransferConfig, duration_label, option_durations, run

    assert TransferConfig().dynamics == "bacon2017"
    config = TransferConfig(variants=("OC 4",), seeds=2, episodes=100, max_steps=200, duration_costs=(0.0, 0.05))
    summary = run(config, tmp_path / "run", progress=False, tensorboard=False)
    assert summary["floor_before"] == pytest.approx(12.056, abs=5e-4)          # the bacon2017 floor of G1
    record = json.loads((tmp_path / "run" / "durations.json").read_text(encoding="utf-8"))
    assert (tmp_path / "run" / "durations.png").stat().st_size > 0 and (tmp_path / "run" / "transfer.png").exists()
    rows = _rows(tmp_path / "run")
    for label in ("OC 4", duration_label(0.0)):      # same seed, same config (η = 0): the same episodes
        steps = np.array([[r["steps"] for r in rows if r["variant"] == label and r["seed"] == s] for s in (0, 1)])
        decisions = np.array([[r["decisions"] for r in rows if r["variant"] == label and r["seed"] == s]
                              for s in (0, 1)])
        np.testing.assert_allclose(record["last_100"][duration_label(0.0)], option_durations(steps, decisions),
                                   atol=1e-4)
    assert summary["option duration (last 100)"][duration_label(0.05)] > 1.0
    for kw, word in [({"dynamics": "bacon"}, "dynamics"), ({"duration_costs": (-0.1,)}, "deliberation_cost"),
                     ({"deliberation_cost": -1.0}, "deliberation_cost")]:
        with pytest.raises(ValueError, match=word):
            TransferConfig(**kw)


def _rows(run_dir):
    from skillworks.runs import CsvLog

    return CsvLog(run_dir / "metrics.csv").rows()
