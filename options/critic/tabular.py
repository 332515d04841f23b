"""Tabular option-critic (Bacon, Harb & Precup 2017, Algorithm 1) on a world with exact tables.

Parameterisation (Boltzmann ``π_θ``, sigmoid ``β_ϑ``), values and gradient
theorems: :mod:`options.critic.theory`.  The policy over options is ε-greedy on
``Q_Ω`` (greedy ties broken at random).  Learning rule of
:class:`TabularOptionCritic` on a step ``s, ω, a → r, s′``:

1. critic, intra-option Q-learning, both tables toward one target::

       g = r                                                    if s′ is terminal
       g = r + γ [(1 − β(s′, ω)) Q_Ω(s′, ω) + β(s′, ω) (max_ω′ Q_Ω(s′, ω′) − η)]   otherwise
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

       ϑ[s′, ω] −= α_ϑ β(s′, ω)(1 − β(s′, ω)) (Q_Ω(s′, ω) − V_Ω(s′) + ξ + η)

   with ``V_Ω(s′) = max_ω′ Q_Ω(s′, ω′)`` (``v_omega="max"``, the greedy policy of
   the paper and of the published code) or the ε-greedy expectation
   ``(1 − ε) max + ε · mean`` (``v_omega="policy"``, the exact ``V_Ω`` of the
   policy being run); ``ξ`` (``termination_reg``, default 0) is the margin that
   favours longer options (Bacon et al. 2017's termination regulariser).  ``η``
   (``deliberation_cost``, default 0) is the deliberation cost of Harb, Bacon,
   Klissarov & Precup 2018 ("When waiting is not an option: learning options with
   a deliberation cost"): a cost ``η`` charged on each termination, so it enters
   the critic's target through ``U`` (step 1) and the termination gradient as
   ``A_Ω + η`` — the exact gradient of the objective with that switching cost
   (:func:`~options.critic.theory.termination_gradient_theorem`).  ``ξ`` only
   biases the termination update; ``η`` changes the objective itself.
   Skipped when ``s′`` is terminal or the episode is cut.

4. with probability ``β(s′, ω)`` (after its update) the option ends and a new one
   is drawn ε-greedily from ``Q_Ω(s′, ·)``.

Episodes: ``s0 ~ d0`` (:func:`~options.critic.theory.start_distribution`), then
``a ~ π(·|s, ω)``, ``s′ ~ P(·|s, a)``, reward the env's reward on arriving in
``s′``; an episode ends when ``s′`` is terminal (``success``) or is cut
(``truncated``) after ``max_steps`` steps or when ``learn``'s step budget runs out.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from worlds.validation import declare_fields

from ..core import checkpoint
from ..core.checks import check_positive
from ..core.protocol import Budget, Callback, Learner, episode_stats
from ..core.protocol import check_mask
from .checks import check_option, check_shared
from .theory import boltzmann, sigmoid, start_distribution

__all__ = ["OptionCriticConfig", "WorldError", "ModelSampler", "TabularOptionCritic"]

_TABLES = ("q_u", "q_omega", "theta", "vartheta")
_BLOCK = 1 << 16


@declare_fields()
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
    ``termination_reg`` (ξ) and ``deliberation_cost`` (η, ≥ 0) default to 0, the plain
    option-critic; their update equations are in the module docstring.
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
    deliberation_cost: float = 0.0
    max_steps: int = 1000
    seed: int | None = None

    def __post_init__(self):
        check_shared(self)
        for name in ("lr_critic", "lr_intra", "lr_term"):
            check_positive(getattr(self, name), name, allow_zero=True)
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


@dataclass
class ModelSampler:
    """Exact outcome lists of an env's model, as nested Python lists for a numpy-free inner loop.

    For ``(s, a)``: ``cdf[s][a]`` the cumulative probabilities of the successors
    ``succ[s][a]`` (``P(s′|s, a) > 0``), ``reward[s][a]`` their arrival rewards; the
    last cumulative entry is 2 so every ``u ∈ [0, 1)`` falls in a bucket.  Starts:
    ``starts_cdf`` over ``starts`` (the support of ``d0``).
    """

    cdf: list
    succ: list
    reward: list
    terminal: list
    starts_cdf: list
    starts: list
    n_states: int
    n_actions: int

    @classmethod
    def from_env(cls, env: Any) -> ModelSampler:
        """The sampler of ``env``'s ``P``, ``terminal``, arrival rewards and start distribution."""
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
        d0 = start_distribution(u)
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


class TabularOptionCritic(Learner):
    """Tabular option-critic on an env with exact tables (``worlds.grid.GridWorld``); equations in the module docstring.

    The learner steps its own exact sampler of the env's model
    (:class:`ModelSampler`: ``P``, arrival rewards, ``terminal``, start distribution)
    with random numbers pre-drawn from its generator ``self.rng`` and nested
    lists, keeping numpy out of the inner loop; the env itself is neither reset
    nor stepped (each episode's start is drawn from ``d0`` by that generator).
    For the same reason it does not execute through :class:`options.option.Option`
    and :func:`options.execution.run_option` or build
    :class:`options.core.transition.Transition` objects: speed — building one
    ``Transition`` takes ≈ 1 µs, a third of a whole ≈ 3 µs step of this loop, and
    the benchmark's ≥ 10× margin over the reference code rests on this loop.  :meth:`learn` (or
    :meth:`set_env`) swaps in a new env of the same size (the transfer
    experiment moves the goal).

    Tables: ``q_u[s, ω, a]``, ``q_omega[s, ω]``, ``theta[s, ω, a]``, ``vartheta[s, ω]``;
    :meth:`learn` works on list copies and writes them back when it returns, so
    a ``callback`` sees the tables as they were when the call began.
    """

    kind = "learner.option_critic_tabular"
    version = 2

    def __init__(self, env: Any, config: OptionCriticConfig | None = None, **kwargs: Any):
        if config is not None and kwargs:
            raise TypeError("pass either a config or keyword arguments, not both")
        self.config = config if config is not None else OptionCriticConfig(**kwargs)
        self._init_protocol(self.config.seed)
        self.env = None
        self._sampler: ModelSampler | None = None
        self.set_env(env)
        n, A, m = self._sampler.n_states, self._sampler.n_actions, self.config.n_options
        self.q_u = np.zeros((n, m, A))
        self.q_omega = np.zeros((n, m))
        self.theta = np.zeros((n, m, A))
        self.vartheta = np.zeros((n, m))

    # -- environment
    def set_env(self, env: Any) -> None:
        """Use ``env`` (same number of states and actions) from now on; :class:`WorldError` otherwise."""
        sampler = ModelSampler.from_env(env)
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

    def _predict(self, observation: int, state: int | None, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[int, int]:
        """``(action, option)``: the running option (``state``) is kept unless it terminates in ``observation``.

        ``state=None`` (``predict``'s ``episode_start=True``) picks a fresh option.  Deterministic:
        greedy option (lowest index among ties), terminate iff ``β ≥ 1/2``, most probable
        action; stochastic: ``β``, ε-greedy (random ties) and ``π`` drawn from ``self.rng``.
        ``mask`` (``bool[A]``) restricts ``π(·|s, ω)`` to the allowed actions, renormalised.
        """
        s = int(observation)
        if s != observation or not 0 <= s < self.q_u.shape[0]:
            raise ValueError(f"observation {observation!r} is not a state index in [0, {self.q_u.shape[0]})")
        m = self.config.n_options
        check_option(state, m)
        mask = check_mask(mask, self.q_u.shape[2], nonempty=True)
        beta = float(sigmoid(self.vartheta[s, state])) if state is not None else 1.0
        if state is None or (beta >= 0.5 if deterministic else self.rng.random() < beta):
            q = self.q_omega[s]
            if deterministic:
                state = int(np.argmax(q))
            elif self.rng.random() < self.config.epsilon:
                state = int(self.rng.integers(m))
            else:
                best = np.flatnonzero(q == q.max())
                state = int(best[self.rng.integers(len(best))])
        p = boltzmann(self.theta[s, state], self.config.temperature, mask)
        action = int(np.argmax(p)) if deterministic else int(min(np.searchsorted(np.cumsum(p), self.rng.random(),
                                                                                 side="right"), len(p) - 1))
        return action, int(state)

    # -- learning
    def learn(self, env: Any, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> TabularOptionCritic:
        """Option-critic learning on ``env`` (via :meth:`set_env`) until the budget is spent; returns ``self``.

        Per episode, ``options.core.protocol.episode_stats`` with ``decisions = 1 + switches``
        (option choices), ``success`` = reached a terminal state, ``truncated`` = cut by
        ``max_steps`` or by ``total_steps`` (exact: ``num_timesteps`` grows by at most
        ``total_steps``), and ``switches`` (option terminations).  ``callback(stats)``
        returning ``False`` stops after that episode.
        """
        budget = Budget(total_steps, total_episodes)
        self.set_env(env)
        cfg, smp = self.config, self._sampler
        m, A = cfg.n_options, smp.n_actions
        gamma, lr_c, lr_i, lr_t = cfg.gamma, cfg.lr_critic, cfg.lr_intra, cfg.lr_term
        eps, temp, xi, max_steps = cfg.epsilon, cfg.temperature, cfg.termination_reg, cfg.max_steps
        eta = cfg.deliberation_cost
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
        try:
            with budget.progress_bar(progress_bar, "option-critic") as bar:
                while not budget.spent:
                    left = budget.steps_left
                    limit = max_steps if left is None else min(max_steps, left)
                    if len(buf) - i < need:
                        buf, i = self.rng.random(max(_BLOCK, need)).tolist(), 0
                    # start state and first option
                    u = buf[i]
                    i += 1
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
                        u = buf[i]
                        i += 1
                        a, acc = A - 1, 0.0
                        for b in actions:
                            acc += p[b]
                            if u < acc:
                                a = b
                                break
                        # world: s′ ~ P(·|s, a)
                        u = buf[i]
                        i += 1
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
                            g = r + gamma * ((1.0 - b2) * qs2[o] + b2 * (vmax - eta))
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
                        if done or steps >= limit:
                            break
                        # 3. termination at s′
                        b2 = beta[s2][o]
                        v = vmax if not v_policy else (1.0 - eps) * vmax + eps * sum(qs2) / m
                        adv = qs2[o] - v + xi + eta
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
                    budget.advance(bar, steps)
                    stats = episode_stats(steps, 1 + switches, ret, done, not done, switches=switches)
                    if self.record_episode(stats, callback):
                        break
        finally:
            self.q_u, self.q_omega = np.array(qu), np.array(qo)
            self.theta, self.vartheta = np.array(th), np.array(vt)
        return self

    # -- persistence (options.core.protocol.Learner.save / load)
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return asdict(self.config), {name: getattr(self, name) for name in _TABLES}

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], *,
                    env: Any) -> TabularOptionCritic:
        learner = cls(env, OptionCriticConfig(**config))
        for name in _TABLES:
            setattr(learner, name, checkpoint.table(arrays, name, getattr(learner, name).shape))
        return learner

