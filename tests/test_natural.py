"""Natural policy gradient and episodic NAC checked exactly on a small MDP.

The truth is computed here, independently of :mod:`skills.natural`: a 3-state, 2-action
MDP with known ``P`` and ``R`` and horizon 3; ``J(θ)`` by backward dynamic programming,
``∇J`` by central finite differences of ``J``, the score ``(e_a − π(s)) ⊗ (x(s), 1)`` of
the softmax-linear policy in closed form, and the visitation-weighted Fisher
``F = Σ_t γ^t Σ_s P(s_t = s) Σ_a π(a|s) ψψᵀ`` from the forward state distribution.
"""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from options.core.checkpoint import CheckpointError
from skills.natural import (EpisodicNAC, Episode, NaturalPolicyGradient, enac_direction, fisher_matrix,
                            natural_direction, npg_direction, score_functions)
from skills.policies import GaussianPolicy, MLPPolicy, SoftmaxPolicy

N_S, N_A, H = 3, 2, 3
X = np.array([[1.0, 0.5], [-0.3, 1.0], [0.4, -0.8]])            # x(s): the policy's observation of state s
_rng = np.random.default_rng(7)
P = _rng.dirichlet(np.ones(N_S), size=(N_S, N_A))                 # P[s, a, s']
R = _rng.normal(size=(N_S, N_A))                                  # R[s, a]
P0 = np.array([0.5, 0.3, 0.2])
THETA = 0.5 * _rng.normal(size=6)                                 # W (2×2, row-major), then b (2)


def policy_at(theta) -> MLPPolicy:
    """``π(a|s) = softmax(W x(s) + b)_a``: a linear MLPPolicy holding ``theta``."""
    p = MLPPolicy(2, N_A, hidden=(), seed=0)
    p.set_params(theta)
    return p


def probs(theta) -> np.ndarray:
    W, b = np.asarray(theta[:4]).reshape(N_A, 2), np.asarray(theta[4:])
    z = X @ W.T + b
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)                       # [s, a]


def score(theta, s: int, a: int) -> np.ndarray:
    e = np.eye(N_A)[a] - probs(theta)[s]
    return np.concatenate([np.outer(e, X[s]).ravel(), e])


def q_tables(theta, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon ``Q_t(s, a) = R + γ Σ_s' P V_{t+1}(s')`` and ``V_t = Σ_a π Q_t`` (``V_H = 0``)."""
    pi = probs(theta)
    Q, V = np.zeros((H, N_S, N_A)), np.zeros((H + 1, N_S))
    for t in range(H - 1, -1, -1):
        Q[t] = R + gamma * P @ V[t + 1]
        V[t] = (pi * Q[t]).sum(axis=1)
    return Q, V


def J(theta, gamma: float) -> float:
    return float(P0 @ q_tables(theta, gamma)[1][0])


def grad_J(theta, gamma: float, h: float = 1e-5) -> np.ndarray:
    return np.array([(J(theta + h * e, gamma) - J(theta - h * e, gamma)) / (2 * h) for e in np.eye(len(theta))])


def state_distributions(theta) -> np.ndarray:
    pi, mu = probs(theta), np.zeros((H, N_S))
    mu[0] = P0
    for t in range(1, H):
        mu[t] = np.einsum("s,sa,sab->b", mu[t - 1], pi, P)
    return mu


def fisher_exact(theta, weight: float) -> np.ndarray:
    """``Σ_t weight^t Σ_s μ_t(s) Σ_a π(a|s) ψ(s,a)ψ(s,a)ᵀ``."""
    pi, mu = probs(theta), state_distributions(theta)
    return sum(weight ** t * mu[t, s] * pi[s, a] * np.outer(score(theta, s, a), score(theta, s, a))
               for t in range(H) for s in range(N_S) for a in range(N_A))


def all_trajectories(theta) -> tuple[list[Episode], np.ndarray]:
    """Every (s_0, a_0, …, s_{H−1}, a_{H−1}) as an Episode, and its probability."""
    pi, episodes, weights = probs(theta), [], []
    for s0 in range(N_S):
        for rest in itertools.product(range(N_A), *([range(N_S), range(N_A)] * (H - 1))):
            states, actions = [s0, *rest[1::2]], list(rest[0::2])
            p = P0[s0] * np.prod([pi[s, a] for s, a in zip(states, actions)])
            p *= np.prod([P[states[t], actions[t], states[t + 1]] for t in range(H - 1)])
            episodes.append(Episode(X[states], np.array(actions), R[states, actions]))
            weights.append(p)
    return episodes, np.array(weights)


def sampled_trajectories(theta, n: int, seed: int) -> list[Episode]:
    rng = np.random.default_rng(seed)
    pi = probs(theta)
    s = rng.choice(N_S, size=n, p=P0)
    states, actions = [], []
    for _ in range(H):
        a = (rng.random(n) > pi[s, 0]).astype(int)
        states.append(s)
        actions.append(a)
        cum = np.cumsum(P[s, a], axis=1)
        s = (rng.random(n)[:, None] > cum).sum(axis=1).clip(max=N_S - 1)
    S, A = np.array(states).T, np.array(actions).T
    return [Episode(X[S[i]], A[i], R[S[i], A[i]]) for i in range(n)]


def natural_gradient(theta, gamma: float) -> np.ndarray:
    return np.linalg.pinv(fisher_exact(theta, gamma)) @ grad_J(theta, gamma)


# ---------------------------------------------------------------------- scores
def test_score_functions_match_the_closed_form_softmax_score():
    obs = np.repeat(X, N_A, axis=0)
    acts = np.tile(np.arange(N_A), N_S)
    got = score_functions(policy_at(THETA), obs, acts)
    want = np.array([score(THETA, s, a) for s in range(N_S) for a in range(N_A)])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_score_functions_of_the_pendulum_softmax_policy_are_finite_differences_of_log_pi():
    policy = SoftmaxPolicy(seed=0)
    theta = np.random.default_rng(1).normal(size=policy.get_params().size)
    obs = np.array([[0.3, -1.0], [2.5, 4.0], [5.9, 0.2]])
    acts = np.array([0, 2, 1])

    def logp(th):
        policy.set_params(th)
        with torch.no_grad():
            return torch.log_softmax(policy.logits(torch.as_tensor(obs)), -1).numpy()[np.arange(3), acts]

    fd = np.array([(logp(theta + 1e-6 * e) - logp(theta - 1e-6 * e)) / 2e-6 for e in np.eye(theta.size)]).T
    policy.set_params(theta)
    np.testing.assert_allclose(score_functions(policy, obs, acts), fd, atol=1e-7)


# ---------------------------------------------------------------------- exact expectations
@pytest.mark.parametrize("gamma", [1.0, 0.8])
@pytest.mark.parametrize("baseline", [True, False])
def test_npg_on_every_trajectory_weighted_by_its_probability_is_exactly_F_pinv_grad_J(gamma, baseline):
    episodes, weights = all_trajectories(THETA)
    x, g, F = npg_direction(policy_at(THETA), episodes, gamma, ridge=0.0, weights=weights, baseline=baseline)
    np.testing.assert_allclose(g, grad_J(THETA, gamma), atol=1e-8)
    np.testing.assert_allclose(F, fisher_exact(THETA, gamma), atol=1e-12)
    np.testing.assert_allclose(x, natural_gradient(THETA, gamma), atol=1e-7)
    assert np.linalg.matrix_rank(F) == N_S * (N_A - 1)                 # the softmax Fisher is singular


@pytest.mark.parametrize("gamma", [1.0, 0.8])
def test_the_compatible_critic_least_squares_weights_are_the_natural_gradient(gamma):
    """Sutton et al. 2000 / Kakade 2002: ``argmin_w Σ_t γ^t Σ_s μ_t Σ_a π (ψᵀw − Q_t)²`` solves ``Fw = ∇J``."""
    Q, _ = q_tables(THETA, gamma)
    pi, mu = probs(THETA), state_distributions(THETA)
    rows = [(t, s, a) for t in range(H) for s in range(N_S) for a in range(N_A)]
    psi = np.array([score(THETA, s, a) for _, s, a in rows])
    rho = np.array([gamma ** t * mu[t, s] * pi[s, a] for t, s, a in rows])
    q = np.array([Q[t, s, a] for t, s, a in rows])
    w = natural_direction(fisher_matrix(psi, rho), psi.T @ (rho * q))
    np.testing.assert_allclose(w, natural_gradient(THETA, gamma), atol=1e-7)
    root = np.sqrt(rho)[:, None]
    lstsq = np.linalg.lstsq(root * psi, root[:, 0] * q, rcond=None)[0]      # the critic fitted directly
    np.testing.assert_allclose(lstsq, w, atol=1e-8)


def test_exact_episodic_nac_regression_with_gamma_one_is_F_pinv_grad_J_and_its_constant_is_J():
    episodes, weights = all_trajectories(THETA)
    w, j = enac_direction(policy_at(THETA), episodes, 1.0, ridge=0.0, weights=weights)
    np.testing.assert_allclose(w, natural_gradient(THETA, 1.0), atol=1e-7)
    assert j == pytest.approx(J(THETA, 1.0), abs=1e-10)


def test_exact_episodic_nac_with_gamma_below_one_is_the_natural_gradient_under_gamma_squared_visitation():
    """``φ_e`` and ``R_e`` both carry ``γ^t``: the fit weights steps by ``γ^{2t}``, so it is not ``F_γ⁺∇J``."""
    gamma = 0.8
    episodes, weights = all_trajectories(THETA)
    w, j = enac_direction(policy_at(THETA), episodes, gamma, ridge=0.0, weights=weights)
    Q, V = q_tables(THETA, gamma)
    pi, mu = probs(THETA), state_distributions(THETA)
    g2 = sum(gamma ** (2 * t) * mu[t, s] * pi[s, a] * score(THETA, s, a) * (Q[t, s, a] - V[t, s])
             for t in range(H) for s in range(N_S) for a in range(N_A))
    np.testing.assert_allclose(w, np.linalg.pinv(fisher_exact(THETA, gamma ** 2)) @ g2, atol=1e-8)
    assert j == pytest.approx(J(THETA, gamma), abs=1e-10)
    assert np.linalg.norm(w - natural_gradient(THETA, gamma)) > 1e-2 * np.linalg.norm(w)


def test_the_natural_direction_moves_the_policy_alike_under_a_rescaled_parameterisation():
    """Scaling the observations by 3 scales ``W`` by 1/3: the natural step changes the logits identically
    (Amari 1998: the natural gradient is covariant), the plain gradient does not."""
    episodes, weights = all_trajectories(THETA)
    scaled = [Episode(3 * e.obs, e.actions, e.rewards) for e in episodes]
    theta3 = np.concatenate([THETA[:4] / 3, THETA[4:]])
    x1, g1, _ = npg_direction(policy_at(THETA), episodes, 1.0, weights=weights)
    x3, g3, _ = npg_direction(policy_at(theta3), scaled, 1.0, weights=weights)

    def logit_change(d, obs):
        return obs @ d[:4].reshape(N_A, 2).T + d[4:]

    np.testing.assert_allclose(logit_change(x3, 3 * X), logit_change(x1, X), atol=1e-8)
    assert np.abs(logit_change(g3, 3 * X) - logit_change(g1, X)).max() > 1e-2


# ---------------------------------------------------------------------- sampled estimates
def test_sampled_npg_and_enac_converge_to_the_exact_natural_gradient():
    """40 000 sampled episodes: both estimates within 5 % (relative, Euclidean) of ``F⁺∇J`` (γ = 1)."""
    episodes = sampled_trajectories(THETA, 40_000, seed=3)
    truth = natural_gradient(THETA, 1.0)
    x, _, _ = npg_direction(policy_at(THETA), episodes, 1.0)
    w, j = enac_direction(policy_at(THETA), episodes, 1.0)
    assert np.linalg.norm(x - truth) < 0.05 * np.linalg.norm(truth)
    assert np.linalg.norm(w - truth) < 0.05 * np.linalg.norm(truth)
    assert j == pytest.approx(J(THETA, 1.0), abs=0.05)
    few = npg_direction(policy_at(THETA), episodes[:50], 1.0)[0]          # and it is a sample estimate
    assert np.linalg.norm(few - truth) > np.linalg.norm(x - truth)


def test_ridge_solves_the_regularised_system():
    F = fisher_exact(THETA, 1.0)
    g = grad_J(THETA, 1.0)
    x = natural_direction(F, g, ridge=0.1)
    np.testing.assert_allclose((F + 0.1 * np.eye(6)) @ x, g, atol=1e-12)


# ---------------------------------------------------------------------- learning on the MDP
class SmallMDP(gym.Env):
    """The MDP above as a gymnasium world: observation ``x(s)``, truncated after ``H`` steps."""

    def __init__(self):
        self.observation_space = spaces.Box(-2.0, 2.0, (2,), np.float64)
        self.action_space = spaces.Discrete(N_A)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s, self.t = int(self.np_random.choice(N_S, p=P0)), 0
        return X[self.s].copy(), {}

    def step(self, action):
        r = float(R[self.s, action])
        self.s = int(self.np_random.choice(N_S, p=P[self.s, action]))
        self.t += 1
        return X[self.s].copy(), r, False, self.t >= H, {}


@pytest.mark.parametrize("cls", [NaturalPolicyGradient, EpisodicNAC])
def test_learning_on_the_small_mdp_raises_the_exact_return(cls):
    env = SmallMDP()
    learner = cls(env, MLPPolicy(2, N_A, hidden=(), seed=0), gamma=1.0, lr=0.2, episodes_per_update=50, seed=0)
    j0 = J(learner.policy.get_params(), 1.0)
    learner.learn(env, total_episodes=2000)
    best = float(P0 @ _optimal_values())
    assert J(learner.policy.get_params(), 1.0) > j0 + 0.8 * (best - j0)
    stats = learner.episode_stats[-1]
    assert stats["steps"] == H and stats["truncated"] and not stats["success"]
    assert stats["reward_sum"] == pytest.approx(stats["return"])                    # γ = 1


def _optimal_values() -> np.ndarray:
    V = np.zeros(N_S)
    for _ in range(H):
        V = (R + P @ V).max(axis=1)
    return V


@pytest.mark.parametrize("cls", [NaturalPolicyGradient, EpisodicNAC])
def test_save_load_round_trip_continues_identically(cls, tmp_path):
    env = SmallMDP()
    learner = cls(env, MLPPolicy(2, N_A, hidden=(), seed=0), gamma=0.9, lr=0.3, episodes_per_update=4,
                  ridge=0.01, seed=5).learn(env, total_episodes=10)
    loaded = cls.load(learner.save(tmp_path / "nat"), env=SmallMDP())
    assert loaded.cfg == learner.cfg
    np.testing.assert_array_equal(loaded.policy.get_params(), learner.policy.get_params())
    twin = SmallMDP()
    twin.np_random = np.random.Generator(np.random.PCG64())
    twin.np_random.bit_generator.state = env.np_random.bit_generator.state
    learner.learn(env, total_episodes=8)
    loaded.learn(twin, total_episodes=8)
    np.testing.assert_array_equal(loaded.policy.get_params(), learner.policy.get_params())
    assert loaded.episode_stats == learner.episode_stats
    with pytest.raises(CheckpointError, match="unexpected keywords"):
        cls.load(tmp_path / "nat.npz", env=env, features=None)


# ---------------------------------------------------------------------- bad input
CONFIG = r"Natural(PG)?Config: "


@pytest.mark.parametrize("kwargs, error, match", [
    ({"gamma": 0.0}, ValueError, CONFIG + r"gamma = 0.0: must be a finite real number in \(0, 1\]$"),
    ({"gamma": 1.5}, ValueError, CONFIG + r"gamma = 1.5: must be a finite real number in \(0, 1\]$"),
    ({"lr": 0.0}, ValueError, CONFIG + "lr = 0.0: must be a finite real number > 0$"),
    ({"lr": float("nan")}, ValueError, CONFIG + "lr = nan: must be a finite real number > 0$"),
    ({"lr": True}, TypeError, CONFIG + r"lr = True: must be a finite real number > 0 \(got bool\)"),
    ({"episodes_per_update": 0}, ValueError, CONFIG + r"episodes_per_update = 0: must be an integer in \[1, 1048576\]"),
    ({"episodes_per_update": 2.5}, TypeError, CONFIG + r"episodes_per_update = 2.5: must be an integer in .* \(got float\)"),
    ({"ridge": -1.0}, ValueError, CONFIG + "ridge = -1.0: must be a finite real number ≥ 0$"),
    ({"ridge": "big"}, TypeError, CONFIG + r"ridge = 'big': must be a finite real number ≥ 0 \(got str\)"),
])
@pytest.mark.parametrize("cls", [NaturalPolicyGradient, EpisodicNAC])
def test_bad_configuration_is_refused_naming_the_parameter(cls, kwargs, error, match):
    with pytest.raises(error, match=match):
        cls(SmallMDP(), MLPPolicy(2, N_A, hidden=()), **kwargs)


def test_bad_policies_baselines_and_arrays_are_refused():
    with pytest.raises(TypeError, match="categorical .* got GaussianPolicy"):
        EpisodicNAC(SmallMDP(), GaussianPolicy(2, 1))
    with pytest.raises(TypeError, match="categorical .* got str"):
        score_functions("policy", X, np.zeros(3, int))
    with pytest.raises(ValueError, match="baseline must be True or False, got 'yes'"):
        NaturalPolicyGradient(SmallMDP(), MLPPolicy(2, N_A, hidden=()), baseline="yes")
    policy = policy_at(THETA)
    with pytest.raises(ValueError, match=r"actions must lie in \[0, 2\), got values in \[0, 2\]"):
        score_functions(policy, X, np.array([0, 1, 2]))
    with pytest.raises(ValueError, match="actions must be 3 integer indices"):
        score_functions(policy, X, np.array([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match=r"fisher must be \(P, P\) and gradient \(P,\)"):
        natural_direction(np.eye(3), np.ones(2))
    with pytest.raises(ValueError, match="fisher and gradient must be finite"):
        natural_direction(np.eye(2), np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="weights must be 3 finite numbers"):
        fisher_matrix(np.ones((3, 2)), [1.0, -1.0, 1.0])
    episodes = sampled_trajectories(THETA, 4, seed=0)
    with pytest.raises(ValueError, match="weights must be 4 finite numbers ≥ 0 with a positive sum"):
        enac_direction(policy, episodes, 1.0, weights=[0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="at least one Episode"):
        npg_direction(policy, [], 1.0)
    with pytest.raises(TypeError, match="Episode objects"):
        enac_direction(policy, [(X, [0, 1, 0], [0.0, 0.0, 0.0])], 1.0)
    with pytest.raises(ValueError, match="an Episode needs T ≥ 1"):
        Episode(X, np.array([0, 1]), np.zeros(3))


# ---------------------------------------------------------------------- the pendulum experiment's measure
def test_episodes_to_level_is_the_first_full_window_whose_mean_reaches_the_level():
    from skillworks.experiments.pendulum_natural import episodes_to_level, make_learner

    returns = [-900, -900, -700, -700, -900, -600]
    assert episodes_to_level(returns, -800, window=2) == 3                # mean(−900, −700) = −800 at 2–3
    assert episodes_to_level(returns, -790, window=2) == 4                # mean(−700, −700) at episodes 3–4
    assert episodes_to_level(returns, -750, window=3) == 6                # mean(−700, −900, −600) = −733
    assert episodes_to_level(returns, -500, window=2) == float("inf")
    assert episodes_to_level(returns[:1], -1000, window=2) == float("inf")  # no full window yet
    with pytest.raises(ValueError, match="window = 0: must be an integer ≥ 1"):
        episodes_to_level(returns, -800, window=0)
    with pytest.raises(ValueError, match="method must be one of .* got 'SARSA'"):
        make_learner("SARSA", SmallMDP(), 0)
