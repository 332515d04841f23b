"""Option-critic (Bacon, Harb & Precup 2017): tabular, and in torch for continuous observations.

The agent runs ``m`` options at once learnt end to end.  Option ``ω`` has a
Boltzmann intra-option policy and a sigmoid termination,

    π_θ(a | s, ω) = exp(θ[s, ω, a] / T) / Σ_b exp(θ[s, ω, b] / T)        (temperature T)
    β_ϑ(s, ω)     = σ(ϑ[s, ω]) = 1 / (1 + exp(−ϑ[s, ω])),

and the policy over options is ε-greedy on ``Q_Ω``.  Values (the augmented
chain on state–option pairs, ``c(s′) = 0`` if ``s′`` is terminal, else 1):

    Q_Ω(s, ω)    = Σ_a π(a|s, ω) Q_U(s, ω, a)
    Q_U(s, ω, a) = r(s, a) + γ Σ_s′ P(s′|s, a) c(s′) U(ω, s′)
    U(ω, s′)     = (1 − β(s′, ω)) Q_Ω(s′, ω) + β(s′, ω) V_Ω(s′)
    V_Ω(s′)      = Σ_ω π_Ω(ω|s′) Q_Ω(s′, ω)

Gradient theorems (objective ``J = Σ_s0 d0(s0) V_Ω(s0)``):

* intra-option policy gradient —
  ``∂J/∂θ = Σ_{s,ω} μ(s, ω) Σ_a ∂π(a|s, ω)/∂θ · Q_U(s, ω, a)`` with ``μ`` the
  discounted occupancy of the pairs ``(s_t, ω_t)`` (``μ = x0ᵀ(I − γM)⁻¹``,
  ``x0(s, ω) = d0(s) π_Ω(ω|s)``, ``M`` the pair-to-pair transition matrix);
  for the Boltzmann policy ``∂π(a)/∂θ[s, ω, b] = π(a)(1[a = b] − π(b)) / T``.
* termination gradient —
  ``∂J/∂ϑ = −Σ_{s′,ω} μ_U(s′, ω) · ∂β(s′, ω)/∂ϑ · A_Ω(s′, ω)``,
  ``A_Ω(s′, ω) = Q_Ω(s′, ω) − V_Ω(s′)``, with ``μ_U`` the discounted occupancy
  of *arrivals* in ``s′`` with ``ω`` still running (before its termination is
  drawn), ``μ_U = γ x1ᵀ(I − γN)⁻¹``, ``x1`` the distribution of ``(s1, ω0)``.
  For the sigmoid ``∂β/∂ϑ = β(1 − β)``.

:func:`exact_option_values`, :func:`policy_gradient_theorem`,
:func:`termination_gradient_theorem` and :func:`exact_objective` compute these
exactly for a :class:`~options.models.TabularMDP` (the tests compare the
theorems to finite differences of :func:`exact_objective`).

Learning rule of :class:`TabularOptionCritic` (the paper's Algorithm 1), on a
step ``s, ω, a → r, s′``:

1. critic, intra-option Q-learning, both tables toward one target::

       g = r                                                    if s′ is terminal
       g = r + γ [(1 − β(s′, ω)) Q_Ω(s′, ω) + β(s′, ω) max_ω′ Q_Ω(s′, ω′)]   otherwise
       Q_U(s, ω, a) += α_c (g − Q_U(s, ω, a))
       Q_Ω(s, ω)    += α_c (g − Q_Ω(s, ω))

2. intra-option policy, with the updated ``Q_U`` (``b = Q_Ω(s, ω)`` with
   ``baseline=True``, else ``b = 0``)::

       θ[s, ω, :] += α_θ (e_a − π(·|s, ω)) (Q_U(s, ω, a) − b)

   i.e. ``α_θ · T · ∇_θ log π(a|s, ω) · (Q_U − b)`` — the step of the published
   code, which leaves out the ``1/T`` of the exact gradient (at ``T = 0.01`` it
   would multiply the step by 100).

3. termination, at the *next* state ``s′`` for the option that was running
   there, fed by ``Q_Ω`` (not ``Q_U``)::

       ϑ[s′, ω] −= α_ϑ β(s′, ω)(1 − β(s′, ω)) (Q_Ω(s′, ω) − V_Ω(s′) + ξ)

   with ``V_Ω(s′) = max_ω′ Q_Ω(s′, ω′)`` (``v_omega="max"``, the greedy policy of
   the paper and of the published code) or the ε-greedy expectation
   ``(1 − ε) max + ε · mean`` (``v_omega="policy"``, the exact ``V_Ω`` of the
   policy being run); ``ξ`` (``termination_reg``, default 0) is the margin that
   favours longer options.  Skipped when ``s′`` is terminal.

4. with probability ``β(s′, ω)`` (after its update) the option ends and a new one
   is drawn ε-greedily from ``Q_Ω(s′, ·)`` (greedy ties broken at random).

:class:`TorchOptionCritic` uses the same equations with a small MLP: features
``φ(s)``, heads ``Q_Ω(φ)``, ``β(φ)`` and the policy logits; ``Q_U(s, ω, a)`` is
estimated by the one-step target ``g`` itself (its expectation given ``s, ω, a``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from . import checkpoint
from .models import TabularMDP, min_expected_steps

__all__ = [
    "ExactOptionValues", "boltzmann", "sigmoid", "exact_option_values", "exact_objective",
    "policy_gradient_theorem", "termination_gradient_theorem", "mean_floor",
    "OptionCriticConfig", "TabularOptionCritic", "TransferRun", "four_rooms_transfer", "transfer_goal", "transfer_goals", "TorchOptionCriticConfig", "TorchOptionCritic",
]


# ======================================================================== exact values & theorems
def boltzmann(theta: np.ndarray, temperature: float) -> np.ndarray:
    """``softmax(θ / T)`` over the last axis."""
    z = np.asarray(theta, float) / temperature
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def sigmoid(x: np.ndarray) -> np.ndarray:
    """``1 / (1 + exp(−x))``."""
    return 1.0 / (1.0 + np.exp(-np.asarray(x, float)))


@dataclass(frozen=True)
class ExactOptionValues:
    """``q_omega[s, ω]``, ``q_u[s, ω, a]``, ``u[s′, ω]`` = U(ω, s′), ``v[s]`` = V_Ω(s) (module docstring)."""

    q_omega: np.ndarray
    q_u: np.ndarray
    u: np.ndarray
    v: np.ndarray


def _check_policies(mdp: TabularMDP, pi: np.ndarray, beta: np.ndarray, pi_omega: np.ndarray):
    n, A = mdp.n_states, mdp.n_actions
    m = pi_omega.shape[1] if pi_omega.ndim == 2 else -1
    if pi.shape != (n, m, A) or beta.shape != (n, m) or pi_omega.shape != (n, m):
        raise ValueError(f"expected pi[{n}, m, {A}], beta[{n}, m], pi_omega[{n}, m]; "
                         f"got {pi.shape}, {beta.shape}, {pi_omega.shape}")
    return n, m, A


def _pair_matrix(mdp: TabularMDP, pi, beta, pi_omega) -> np.ndarray:
    """``M[(s, ω), (s′, ω′)]``: one step of the pair chain (option kept or re-chosen at ``s′``)."""
    n, m, A = _check_policies(mdp, pi, beta, pi_omega)
    cont = (~mdp.terminal).astype(float)
    step = np.einsum("swa,sat->swt", pi, mdp.P) * cont[None, None, :]          # [s, ω, s′]
    stay = step * (1.0 - beta.T)[None, :, :]                                   # [s, ω, s′]
    M = np.einsum("swt,tv->swtv", step * beta.T[None, :, :], pi_omega)         # switch to ω′ ~ π_Ω(·|s′)
    M[:, np.arange(m), :, np.arange(m)] += stay.transpose(1, 0, 2)
    M[mdp.terminal] = 0.0
    return M.reshape(n * m, n * m)


def exact_option_values(mdp: TabularMDP, gamma: float, pi: np.ndarray, beta: np.ndarray,
                        pi_omega: np.ndarray) -> ExactOptionValues:
    """Solve the augmented chain ``Q_Ω = r_π + γ M Q_Ω`` exactly (module docstring)."""
    pi, beta, pi_omega = (np.asarray(x, float) for x in (pi, beta, pi_omega))
    n, m, A = _check_policies(mdp, pi, beta, pi_omega)
    r = np.einsum("swa,sa->sw", pi, mdp.R)
    r[mdp.terminal] = 0.0
    M = _pair_matrix(mdp, pi, beta, pi_omega)
    q = np.linalg.solve(np.eye(n * m) - gamma * M, r.reshape(-1)).reshape(n, m)
    v = (pi_omega * q).sum(axis=1)
    u = (1.0 - beta) * q + beta * v[:, None]
    u[mdp.terminal] = 0.0
    q_u = mdp.R[:, None, :] + gamma * np.einsum("sat,tw->swa", mdp.P, u)
    q_u[mdp.terminal] = 0.0
    return ExactOptionValues(q, q_u, u, v)


def _start(mdp: TabularMDP, d0: np.ndarray | None) -> np.ndarray:
    if d0 is None:
        d0 = (~mdp.terminal).astype(float)
    d0 = np.asarray(d0, float)
    return d0 / d0.sum()


def exact_objective(mdp: TabularMDP, gamma: float, theta: np.ndarray, vartheta: np.ndarray,
                    pi_omega: np.ndarray, temperature: float, d0: np.ndarray | None = None) -> float:
    """``J = Σ_s d0(s) V_Ω(s)`` for Boltzmann ``π = softmax(θ/T)`` and ``β = σ(ϑ)`` (d0 uniform by default)."""
    vals = exact_option_values(mdp, gamma, boltzmann(theta, temperature), sigmoid(vartheta), pi_omega)
    return float(_start(mdp, d0) @ vals.v)


def policy_gradient_theorem(mdp: TabularMDP, gamma: float, theta: np.ndarray, vartheta: np.ndarray,
                            pi_omega: np.ndarray, temperature: float, d0: np.ndarray | None = None) -> np.ndarray:
    """``∂J/∂θ[s, ω, b] = μ(s, ω) π(b|s, ω) (Q_U(s, ω, b) − Q_Ω(s, ω)) / T`` from exact values and occupancies."""
    pi, beta = boltzmann(theta, temperature), sigmoid(vartheta)
    vals = exact_option_values(mdp, gamma, pi, beta, pi_omega)
    n, m, _ = pi.shape
    x0 = (_start(mdp, d0)[:, None] * pi_omega).reshape(-1)
    M = _pair_matrix(mdp, pi, beta, pi_omega)
    mu = np.linalg.solve((np.eye(n * m) - gamma * M).T, x0).reshape(n, m)
    return mu[:, :, None] * pi * (vals.q_u - vals.q_omega[:, :, None]) / temperature


def termination_gradient_theorem(mdp: TabularMDP, gamma: float, theta: np.ndarray, vartheta: np.ndarray,
                                 pi_omega: np.ndarray, temperature: float,
                                 d0: np.ndarray | None = None) -> np.ndarray:
    """``∂J/∂ϑ[s′, ω] = −μ_U(s′, ω) β(1 − β)(s′, ω) (Q_Ω(s′, ω) − V_Ω(s′))`` (arrival occupancy ``μ_U``)."""
    pi, beta = boltzmann(theta, temperature), sigmoid(vartheta)
    vals = exact_option_values(mdp, gamma, pi, beta, pi_omega)
    n, m, _ = pi.shape
    cont = (~mdp.terminal).astype(float)
    step = np.einsum("swa,sat->swt", pi, mdp.P) * cont[None, None, :]          # [s, ω̃, s′]
    # Arrival at (s, ω): keep ω w.p. 1 − β(s, ω) or re-choose ω̃ ~ π_Ω(·|s); then step with ω̃.
    choose = beta[:, :, None] * pi_omega[:, None, :]                           # [s, ω, ω̃]
    choose[:, np.arange(m), np.arange(m)] += 1.0 - beta
    N = np.einsum("swv,svt->swtv", choose, step)                              # [s, ω, s′, ω̃]
    N[mdp.terminal] = 0.0
    x1 = np.einsum("s,sw,swt->tw", _start(mdp, d0), pi_omega, step).reshape(-1)
    mu_u = gamma * np.linalg.solve((np.eye(n * m) - gamma * N.reshape(n * m, n * m)).T, x1).reshape(n, m)
    adv = vals.q_omega - vals.v[:, None]
    grad = -mu_u * beta * (1.0 - beta) * adv
    grad[mdp.terminal] = 0.0
    return grad


# ======================================================================== optimal floor
def mean_floor(env) -> float:
    """The optimal floor: mean over the env's start distribution (uniform over the non-goal cells when
    ``start`` is None) of the optimal expected steps to the goal, by value iteration
    (:func:`options.models.min_expected_steps`: ``T(s) = 1 + min_a Σ_s′ P(s′|s, a) T(s′)``, ``T(goal) = 0``)."""
    u = getattr(env, "unwrapped", env)
    return float(_start_distribution(u) @ min_expected_steps(TabularMDP.from_env(u)))


# ======================================================================== tabular learner
def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _check_shared(cfg) -> None:
    """Checks common to both configs: ``n_options``, ``gamma``, ``epsilon``, ``temperature``,
    ``termination_reg``, ``max_steps``."""
    cfg.n_options = _positive_int("n_options", cfg.n_options)
    cfg.max_steps = _positive_int("max_steps", cfg.max_steps)
    if not 0.0 <= cfg.gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {cfg.gamma!r}")
    if not 0.0 <= cfg.epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {cfg.epsilon!r}")
    if not (math.isfinite(cfg.temperature) and cfg.temperature > 0.0):
        raise ValueError(f"temperature must be a finite number > 0, got {cfg.temperature!r}")
    if not math.isfinite(cfg.termination_reg):
        raise ValueError(f"termination_reg must be finite, got {cfg.termination_reg!r}")


def _check_option(state: Any, m: int) -> None:
    if state is not None and (isinstance(state, bool) or int(state) != state or not 0 <= state < m):
        raise ValueError(f"state (the running option) must be an option index in [0, {m}), got {state!r}")


def _check_episodes(n_episodes: Any) -> int:
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes < 0:
        raise ValueError(f"n_episodes must be a non-negative integer, got {n_episodes!r}")
    return int(n_episodes)


@dataclass
class OptionCriticConfig:
    """Hyper-parameters of :class:`TabularOptionCritic`.

    Defaults: the paper's four-rooms learning rates (critic 0.5, intra-option
    0.25, termination 0.25), ε = 0.01 and γ = 0.99, with the ``Q_Ω`` baseline on
    and temperature 0.1.  :meth:`reference` gives the published code's run
    (temperature 1e-2, no baseline): there the first action tried in a state is
    pushed to probability ≈ 1 by its positive ``Q_U`` and stays locked in
    (measured on the four rooms: 2.6× the optimal floor at episodes 900–1000,
    against 1.1× with the defaults; ``benchmarks/bench_option_critic.py``).
    """

    n_options: int = 4
    gamma: float = 0.99
    lr_critic: float = 0.5
    lr_intra: float = 0.25
    lr_term: float = 0.25
    epsilon: float = 0.01
    temperature: float = 0.1
    baseline: bool = True
    v_omega: Literal["max", "policy"] = "max"
    termination_reg: float = 0.0
    max_steps: int = 1000
    seed: int | None = None

    def __post_init__(self):
        _check_shared(self)
        for name in ("lr_critic", "lr_intra", "lr_term"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {value!r}")
        if self.v_omega not in ("max", "policy"):
            raise ValueError(f"v_omega must be 'max' or 'policy', got {self.v_omega!r}")

    @classmethod
    def reference(cls, **kwargs: Any) -> OptionCriticConfig:
        """The published code's four-rooms run: temperature 1e-2, no baseline (other fields as given)."""
        return cls(**({"temperature": 1e-2, "baseline": False} | kwargs))


class WorldError(ValueError):
    """An env the tabular option-critic cannot sample exactly (no ``P``/``terminal`` tables or arrival rewards)."""


def _arrival_rewards(u) -> np.ndarray:
    """Reward on arriving in each state: GridWorld's goal/step rewards, or an ``arrival`` vector."""
    n = u.P.shape[0]
    if hasattr(u, "goal_reward") and hasattr(u, "step_reward"):
        r = np.full(n, float(u.step_reward))
        r[np.asarray(u.terminal, bool)] = float(u.goal_reward)
        return r
    if hasattr(u, "arrival"):
        return np.asarray(u.arrival, float).reshape(n)
    raise WorldError(f"{type(u).__name__} has neither goal_reward/step_reward nor an arrival reward vector")


def _start_distribution(u) -> np.ndarray:
    n = u.P.shape[0]
    start = getattr(u, "start", None)
    d0 = np.zeros(n)
    if start is None:
        d0[~np.asarray(u.terminal, bool)] = 1.0
        return d0 / d0.sum()
    d0[int(start)] = 1.0
    return d0


@dataclass
class _Sampler:
    """Exact outcome lists of an env: for ``(s, a)`` the cumulative probabilities, successors and rewards."""

    cdf: list
    succ: list
    reward: list
    terminal: list
    starts_cdf: list
    starts: list
    n_states: int
    n_actions: int

    @classmethod
    def from_env(cls, env) -> _Sampler:
        u = getattr(env, "unwrapped", env)
        for name in ("P", "terminal"):
            if not hasattr(u, name):
                raise WorldError(f"{type(u).__name__} has no {name!r} table; the tabular option-critic "
                                 "samples the exact model (e.g. worlds.grid.GridWorld)")
        P = np.asarray(u.P, float)
        if P.ndim != 3 or P.shape[0] != P.shape[2]:
            raise WorldError(f"P must have shape [n, n_actions, n], got {P.shape}")
        terminal = np.asarray(u.terminal, bool)
        arrive = _arrival_rewards(u)
        n, A, _ = P.shape
        cdf, succ, reward = [], [], []
        for s in range(n):
            rows_c, rows_s, rows_r = [], [], []
            for a in range(A):
                nz = np.flatnonzero(P[s, a] > 0)
                c = np.cumsum(P[s, a, nz])
                c[-1] = 2.0  # every u in [0, 1) falls in the last bucket at the latest
                rows_c.append(c.tolist())
                rows_s.append(nz.tolist())
                rows_r.append(arrive[nz].tolist())
            cdf.append(rows_c)
            succ.append(rows_s)
            reward.append(rows_r)
        d0 = _start_distribution(u)
        nz = np.flatnonzero(d0 > 0)
        sc = np.cumsum(d0[nz])
        sc[-1] = 2.0
        return cls(cdf, succ, reward, terminal.tolist(), sc.tolist(), nz.tolist(), n, A)

    def probabilities(self) -> np.ndarray:
        """``P[s, a, s′]`` rebuilt from the outcome lists (for checking against the env)."""
        P = np.zeros((self.n_states, self.n_actions, self.n_states))
        for s in range(self.n_states):
            for a in range(self.n_actions):
                c = np.minimum(np.asarray(self.cdf[s][a]), 1.0)
                P[s, a, self.succ[s][a]] += np.diff(np.concatenate([[0.0], c]))
        return P


_BLOCK = 1 << 16


class TabularOptionCritic:
    """Tabular option-critic on an env with exact tables (``worlds.grid.GridWorld``); equations in the module docstring.

    The learner steps its own exact sampler of the env's model (``P``, arrival
    rewards, ``terminal``, start distribution) with pre-drawn random numbers and
    nested lists, keeping numpy out of the inner loop; the env itself is never
    stepped.  :meth:`set_env` swaps in a new env of the same size (the transfer
    experiment moves the goal).

    Tables: ``q_u[s, ω, a]``, ``q_omega[s, ω]``, ``theta[s, ω, a]``, ``vartheta[s, ω]``.
    """

    kind = "learner.option_critic_tabular"
    version = 1

    def __init__(self, env, config: OptionCriticConfig | None = None, **kwargs: Any):
        if config is not None and kwargs:
            raise TypeError("pass either a config or keyword arguments, not both")
        self.config = config if config is not None else OptionCriticConfig(**kwargs)
        self.rng = np.random.default_rng(self.config.seed)
        self.env = None
        self._sampler: _Sampler | None = None
        self.set_env(env)
        n, A, m = self._sampler.n_states, self._sampler.n_actions, self.config.n_options
        self.q_u = np.zeros((n, m, A))
        self.q_omega = np.zeros((n, m))
        self.theta = np.zeros((n, m, A))
        self.vartheta = np.zeros((n, m))
        self.num_episodes = 0

    # -- environment
    def set_env(self, env) -> None:
        """Use ``env`` (same number of states and actions) from now on."""
        sampler = _Sampler.from_env(env)
        if self._sampler is not None and (sampler.n_states, sampler.n_actions) != (
                self._sampler.n_states, self._sampler.n_actions):
            raise WorldError(f"new env has {sampler.n_states} states × {sampler.n_actions} actions, "
                             f"the learner {self._sampler.n_states} × {self._sampler.n_actions}")
        self.env, self._sampler = env, sampler

    # -- policies
    @property
    def pi(self) -> np.ndarray:
        """``π(a|s, ω)`` as ``[n, m, A]``."""
        return boltzmann(self.theta, self.config.temperature)

    @property
    def beta(self) -> np.ndarray:
        """``β(s, ω)`` as ``[n, m]``."""
        return sigmoid(self.vartheta)

    def predict(self, obs: int, state: int | None = None, episode_start: bool | None = None,
                deterministic: bool = False) -> tuple[int, int]:
        """``(action, option)``: the running option (``state``) is kept unless it terminates in ``obs``.

        ``state=None`` or ``episode_start=True`` picks a fresh option.  Deterministic:
        greedy option (lowest index among ties), terminate iff ``β ≥ 1/2``, most probable action.
        """
        s = int(obs)
        if s != obs or not 0 <= s < self.q_u.shape[0]:
            raise ValueError(f"observation {obs!r} is not a state index in [0, {self.q_u.shape[0]})")
        m = self.config.n_options
        _check_option(state, m)
        beta = float(sigmoid(self.vartheta[s, state])) if state is not None else 1.0
        if state is None or episode_start or (beta >= 0.5 if deterministic else self.rng.random() < beta):
            q = self.q_omega[s]
            if deterministic:
                state = int(np.argmax(q))
            elif self.rng.random() < self.config.epsilon:
                state = int(self.rng.integers(m))
            else:
                best = np.flatnonzero(q == q.max())
                state = int(best[self.rng.integers(len(best))])
        p = boltzmann(self.theta[s, state], self.config.temperature)
        action = int(np.argmax(p)) if deterministic else int(min(np.searchsorted(np.cumsum(p), self.rng.random(),
                                                                                 side="right"), len(p) - 1))
        return action, int(state)

    # -- learning
    def learn(self, n_episodes: int, callback: Callable[[int, dict[str, Any]], bool | None] | None = None,
              progress_bar: bool = False) -> list[dict[str, Any]]:
        """Run ``n_episodes`` of option-critic learning; returns per-episode stats.

        Stats: ``steps`` (primitive steps), ``return`` (discounted), ``terminated``
        (reached a terminal state before ``max_steps``), ``switches`` (option terminations).
        ``callback(episode, stats)`` runs after each episode; returning ``False`` stops.
        """
        n_episodes = _check_episodes(n_episodes)
        cfg, smp = self.config, self._sampler
        m, A = cfg.n_options, smp.n_actions
        gamma, lr_c, lr_i, lr_t = cfg.gamma, cfg.lr_critic, cfg.lr_intra, cfg.lr_term
        eps, temp, xi, max_steps = cfg.epsilon, cfg.temperature, cfg.termination_reg, cfg.max_steps
        baseline, v_policy = cfg.baseline, cfg.v_omega == "policy"
        exp = math.exp
        qu, qo = self.q_u.tolist(), self.q_omega.tolist()
        th, vt = self.theta.tolist(), self.vartheta.tolist()
        pi, beta = self.pi.tolist(), self.beta.tolist()
        cdf, succ, rew, term = smp.cdf, smp.succ, smp.reward, smp.terminal
        starts_cdf, starts = smp.starts_cdf, smp.starts
        actions, options = range(A), range(m)
        need = 5 * max_steps + 8
        buf, i = [], 0
        history: list[dict[str, Any]] = []
        bar = tqdm(range(n_episodes), disable=not progress_bar, desc="option-critic", leave=False)
        try:
            for ep in bar:
                if len(buf) - i < need:
                    buf, i = self.rng.random(max(_BLOCK, need)).tolist(), 0
                # start state and first option
                u = buf[i]; i += 1
                k = 0
                while u >= starts_cdf[k]:
                    k += 1
                s = starts[k]
                qs = qo[s]
                if buf[i] < eps:
                    o = int(buf[i + 1] * m)
                else:
                    best = max(qs)
                    ties = [j for j in options if qs[j] == best]
                    o = ties[int(buf[i + 1] * len(ties))]
                i += 2
                steps, ret, disc, switches, done = 0, 0.0, 1.0, 0, False
                while True:
                    # act: a ~ π(·|s, ω)
                    p = pi[s][o]
                    u = buf[i]; i += 1
                    a, acc = A - 1, 0.0
                    for b in actions:
                        acc += p[b]
                        if u < acc:
                            a = b
                            break
                    # world: s′ ~ P(·|s, a)
                    u = buf[i]; i += 1
                    c = cdf[s][a]
                    k = 0
                    while u >= c[k]:
                        k += 1
                    s2, r = succ[s][a][k], rew[s][a][k]
                    done = term[s2]
                    steps += 1
                    ret += disc * r
                    disc *= gamma
                    # 1. critic
                    qs2 = qo[s2]
                    if done:
                        g = r
                    else:
                        b2 = beta[s2][o]
                        vmax = max(qs2)
                        g = r + gamma * ((1.0 - b2) * qs2[o] + b2 * vmax)
                    qsa = qu[s][o]
                    qsa[a] += lr_c * (g - qsa[a])
                    qs = qo[s]
                    qs[o] += lr_c * (g - qs[o])
                    # 2. intra-option policy
                    step = lr_i * (qsa[a] - qs[o] if baseline else qsa[a])
                    if step != 0.0:
                        t = th[s][o]
                        for b in actions:
                            t[b] -= step * p[b]
                        t[a] += step
                        top = max(t)
                        e = [exp((x - top) / temp) for x in t]
                        z = sum(e)
                        pi[s][o] = [x / z for x in e]
                    if done or steps >= max_steps:
                        break
                    # 3. termination at s′
                    b2 = beta[s2][o]
                    v = vmax if not v_policy else (1.0 - eps) * vmax + eps * sum(qs2) / m
                    adv = qs2[o] - v + xi
                    if adv != 0.0:
                        vt[s2][o] -= lr_t * b2 * (1.0 - b2) * adv
                        b2 = 1.0 / (1.0 + exp(-vt[s2][o]))
                        beta[s2][o] = b2
                    # 4. option switch
                    if buf[i] < b2:
                        switches += 1
                        if buf[i + 1] < eps:
                            o = int(buf[i + 2] * m)
                        else:
                            best = max(qs2)
                            ties = [j for j in options if qs2[j] == best]
                            o = ties[int(buf[i + 2] * len(ties))]
                        i += 3
                    else:
                        i += 1
                    s = s2
                stats = {"steps": steps, "return": ret, "terminated": bool(done), "switches": switches}
                history.append(stats)
                self.num_episodes += 1
                if callback is not None and callback(ep, stats) is False:
                    break
        finally:
            self.q_u, self.q_omega = np.array(qu), np.array(qo)
            self.theta, self.vartheta = np.array(th), np.array(vt)
        return history

    # -- persistence
    def save(self, path: str | os.PathLike) -> Path:
        """Tables and configuration in the :mod:`options.checkpoint` format."""
        arrays = {"q_u": self.q_u, "q_omega": self.q_omega, "theta": self.theta, "vartheta": self.vartheta}
        cfg = asdict(self.config) | {"num_episodes": self.num_episodes, "rng_state": self.rng.bit_generator.state}
        return checkpoint.save(path, self.kind, self.version, cfg, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike, env) -> TabularOptionCritic:
        """A learner on ``env`` with the tables of ``path``."""
        meta, arrays = checkpoint.load(path, kind=cls.kind, versions=(cls.version,))
        cfg = dict(meta["config"])
        num = int(cfg.pop("num_episodes", 0))
        rng_state = cfg.pop("rng_state")
        learner = cls(env, OptionCriticConfig(**cfg))
        learner.rng.bit_generator.state = rng_state
        for name in ("q_u", "q_omega", "theta", "vartheta"):
            want = getattr(learner, name).shape
            if name not in arrays or arrays[name].shape != want:
                raise checkpoint.CheckpointError(f"{path}: array {name!r} missing or not of shape {want}")
            setattr(learner, name, arrays[name].astype(float))
        learner.num_episodes = num
        return learner


# ======================================================================== the four-rooms transfer set-up
def transfer_goals(layout=None) -> list:
    """Cells of the lower-right room (the room of ``G2``; hallways excluded), row-major: where the goal moves."""
    from worlds.layouts import FOUR_ROOMS, G2

    layout = FOUR_ROOMS if layout is None else layout
    return sorted(layout.rooms[layout.room_of(G2)])


def transfer_goal(seed: int) -> tuple[int, int]:
    """The new goal of a seed: a cell of :func:`transfer_goals` drawn by ``default_rng([seed, 1])``."""
    goals = transfer_goals()
    return goals[int(np.random.default_rng([int(seed), 1]).integers(len(goals)))]


@dataclass(frozen=True)
class TransferRun:
    """One seed of the transfer experiment: per-episode ``steps``, the new ``goal`` and both floors."""

    steps: np.ndarray
    switches: np.ndarray
    goal: tuple[int, int]
    floor_before: float
    floor_after: float
    seconds: float


def four_rooms_transfer(config: OptionCriticConfig, n_before: int = 1000, n_after: int = 1000,
                        progress_bar: bool = False) -> TransferRun:
    """Bacon et al.'s set-up: four rooms, uniform non-goal starts, goal ``G1`` (east doorway) for
    ``n_before`` episodes, then the cell :func:`transfer_goal` of the config's seed for ``n_after``.

    Floors: :func:`mean_floor` of both goals for the dynamics of :class:`worlds.grid.GridWorld`.
    """
    import time

    from worlds.grid import GridWorld
    from worlds.layouts import G1

    goal = transfer_goal(0 if config.seed is None else config.seed)
    env_a, env_b = GridWorld(start=None, goal=G1), GridWorld(start=None, goal=goal)
    oc = TabularOptionCritic(env_a, config)
    t0 = time.perf_counter()
    hist = oc.learn(n_before, progress_bar=progress_bar)
    oc.set_env(env_b)
    hist += oc.learn(n_after, progress_bar=progress_bar)
    seconds = time.perf_counter() - t0
    return TransferRun(np.array([h["steps"] for h in hist]), np.array([h["switches"] for h in hist]),
                       goal, mean_floor(env_a), mean_floor(env_b), seconds)


# ======================================================================== torch learner
@dataclass
class TorchOptionCriticConfig:
    """Hyper-parameters of :class:`TorchOptionCritic`."""

    n_options: int = 4
    hidden: tuple[int, ...] = (64, 64)
    gamma: float = 0.99
    lr: float = 1e-3
    epsilon: float = 0.05
    temperature: float = 1.0
    termination_reg: float = 0.01
    entropy_reg: float = 0.01
    max_steps: int = 1000
    seed: int | None = None

    def __post_init__(self):
        _check_shared(self)
        self.hidden = tuple(int(h) for h in self.hidden)
        if any(h < 1 for h in self.hidden):
            raise ValueError(f"hidden layer sizes must be positive, got {self.hidden!r}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"lr must be a finite number > 0, got {self.lr!r}")
        for name in ("termination_reg", "entropy_reg"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")


class _OptionCriticNet(nn.Module):
    """``φ = MLP(obs)``; heads ``Q_Ω(φ) ∈ R^m``, ``β(φ) = σ(·) ∈ (0,1)^m``, logits ``[m, A]``."""

    def __init__(self, obs_dim: int, n_actions: int, n_options: int, hidden: tuple[int, ...]):
        super().__init__()
        layers, width = [], obs_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        self.body = nn.Sequential(*layers)
        self.q = nn.Linear(width, n_options)
        self.term = nn.Linear(width, n_options)
        self.logits = nn.Linear(width, n_options * n_actions)
        self.n_options, self.n_actions = n_options, n_actions

    def forward(self, x: torch.Tensor):
        phi = self.body(x)
        return (self.q(phi), torch.sigmoid(self.term(phi)),
                self.logits(phi).view(*x.shape[:-1], self.n_options, self.n_actions))


class TorchOptionCritic:
    """Option-critic with an MLP for ``Box`` observations and ``Discrete`` actions (module docstring).

    Online, one update per step, on the losses (``sg`` = stop-gradient)::

        g      = r + γ (1 − done) sg[(1 − β(s′, ω)) Q_Ω(s′, ω) + β(s′, ω) max_ω′ Q_Ω(s′, ω′)]
        critic = ½ (g − Q_Ω(s, ω))²
        actor  = −log π(a|s, ω) · sg[g − Q_Ω(s, ω)] − η H(π(·|s, ω))      (Q_U estimated by g, baseline Q_Ω)
        term   = (1 − done) β(s′, ω) · sg[Q_Ω(s′, ω) − max_ω′ Q_Ω(s′, ω′) + ξ]

    so the termination gradient is ``∂β(s′, ω) (Q_Ω(s′, ω) − V_Ω(s′) + ξ)`` at ``s′`` as in the tabular case.
    """

    kind = "learner.option_critic_torch"
    version = 1

    def __init__(self, env, config: TorchOptionCriticConfig | None = None, **kwargs: Any):
        if config is not None and kwargs:
            raise TypeError("pass either a config or keyword arguments, not both")
        self.config = config if config is not None else TorchOptionCriticConfig(**kwargs)
        obs_space, act_space = env.observation_space, env.action_space
        if getattr(obs_space, "shape", None) is None or len(obs_space.shape) != 1:
            raise ValueError(f"observation space must be a 1-D Box, got {obs_space}")
        if not hasattr(act_space, "n"):
            raise ValueError(f"action space must be Discrete, got {act_space}")
        self.env = env
        self.obs_dim, self.n_actions = int(obs_space.shape[0]), int(act_space.n)
        self.rng = np.random.default_rng(self.config.seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.rng.integers(2**31)))
            self.net = _OptionCriticNet(self.obs_dim, self.n_actions, self.config.n_options, self.config.hidden)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=self.config.lr)
        self.num_episodes = 0

    def _tensor(self, obs) -> torch.Tensor:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(self.obs_dim))
        if not torch.isfinite(x).all():
            raise ValueError(f"observation has non-finite entries: {obs!r}")
        return x

    def _choose(self, q: torch.Tensor, greedy: bool = False) -> int:
        if not greedy and self.rng.random() < self.config.epsilon:
            return int(self.rng.integers(self.config.n_options))
        return int(torch.argmax(q))

    def predict(self, obs, state: int | None = None, episode_start: bool | None = None,
                deterministic: bool = False) -> tuple[int, int]:
        """``(action, option)`` as :meth:`TabularOptionCritic.predict`."""
        m = self.config.n_options
        _check_option(state, m)
        with torch.no_grad():
            q, beta, logits = self.net(self._tensor(obs))
        if state is None or episode_start or (
                float(beta[state]) >= 0.5 if deterministic else self.rng.random() < float(beta[state])):
            state = self._choose(q, greedy=deterministic)
        p = torch.softmax(logits[state] / self.config.temperature, dim=-1).numpy().astype(float)
        if deterministic:
            return int(np.argmax(p)), int(state)
        return int(min(np.searchsorted(np.cumsum(p), self.rng.random(), side="right"), len(p) - 1)), int(state)

    def learn(self, n_episodes: int, callback: Callable[[int, dict[str, Any]], bool | None] | None = None,
              progress_bar: bool = False) -> list[dict[str, Any]]:
        """Run ``n_episodes`` of online option-critic; stats and callback as :meth:`TabularOptionCritic.learn`."""
        n_episodes = _check_episodes(n_episodes)
        cfg, net, opt = self.config, self.net, self.optimizer
        history = []
        bar = tqdm(range(n_episodes), disable=not progress_bar, desc="option-critic (torch)", leave=False)
        for ep in bar:
            seed = int(self.rng.integers(2**31))
            obs, _ = self.env.reset(seed=seed)
            x = self._tensor(obs)
            q, beta, logits = net(x)
            o = self._choose(q.detach())
            steps, ret, disc, switches, done = 0, 0.0, 1.0, 0, False
            while True:
                logp = torch.log_softmax(logits[o] / cfg.temperature, dim=-1)
                p = logp.detach().exp().numpy().astype(float)
                a = int(min(np.searchsorted(np.cumsum(p), self.rng.random(), side="right"), len(p) - 1))
                obs2, r, terminated, truncated, _ = self.env.step(a)
                steps += 1
                ret += disc * float(r)
                disc *= cfg.gamma
                x2 = self._tensor(obs2)
                q2, beta2, logits2 = net(x2)
                with torch.no_grad():
                    cont = 0.0 if terminated else 1.0
                    u2 = (1.0 - beta2[o]) * q2[o] + beta2[o] * q2.max()
                    g = float(r) + cfg.gamma * cont * u2
                    adv = g - q[o]
                    term_adv = q2[o] - q2.max() + cfg.termination_reg
                entropy = -(logp.exp() * logp).sum()
                loss = (0.5 * (g - q[o]) ** 2 - logp[a] * adv - cfg.entropy_reg * entropy
                        + cont * beta2[o] * term_adv)
                opt.zero_grad()
                loss.backward()
                opt.step()
                done = bool(terminated or truncated) or steps >= cfg.max_steps
                if done:
                    break
                q, beta, logits = net(x2)
                if self.rng.random() < float(beta[o].detach()):
                    switches += 1
                    o = self._choose(q.detach())
            stats = {"steps": steps, "return": ret, "terminated": bool(terminated), "switches": switches}
            history.append(stats)
            self.num_episodes += 1
            if callback is not None and callback(ep, stats) is False:
                break
        return history

    def save(self, path: str | os.PathLike) -> Path:
        """Network ``state_dict`` as arrays plus the configuration (:mod:`options.checkpoint`)."""
        arrays = {f"net.{k}": v.detach().cpu().numpy() for k, v in self.net.state_dict().items()}
        cfg = asdict(self.config) | {"hidden": list(self.config.hidden), "obs_dim": self.obs_dim,
                                     "n_actions": self.n_actions, "num_episodes": self.num_episodes,
                                     "rng_state": self.rng.bit_generator.state}
        return checkpoint.save(path, self.kind, self.version, cfg, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike, env) -> TorchOptionCritic:
        """A learner on ``env`` with the network of ``path``."""
        meta, arrays = checkpoint.load(path, kind=cls.kind, versions=(cls.version,))
        cfg = dict(meta["config"])
        obs_dim, n_actions, num = cfg.pop("obs_dim"), cfg.pop("n_actions"), int(cfg.pop("num_episodes", 0))
        rng_state = cfg.pop("rng_state")
        learner = cls(env, TorchOptionCriticConfig(**cfg))
        learner.rng.bit_generator.state = rng_state
        if (learner.obs_dim, learner.n_actions) != (obs_dim, n_actions):
            raise checkpoint.CheckpointError(f"{path}: network for {obs_dim} observations × {n_actions} actions, "
                                             f"env has {learner.obs_dim} × {learner.n_actions}")
        state = {k[4:]: torch.from_numpy(np.array(v)) for k, v in arrays.items() if k.startswith("net.")}
        try:
            learner.net.load_state_dict(state)
        except RuntimeError as e:
            raise checkpoint.CheckpointError(f"{path}: network weights do not fit ({e})") from None
        learner.num_episodes = num
        return learner
