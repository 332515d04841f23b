"""Policy gradients in torch: REINFORCE (± baseline), one-step actor-critic, PPO with GAE.

Every learner here is an :class:`options.core.protocol.Learner` and speaks its verbs::

    learner = Reinforce(env, MLPPolicy(4, 2), seed=0)     # env: for the spaces
    learner.learn(env, total_steps=None, total_episodes=None, callback=None, progress_bar=False) -> learner
    learner.predict(observation, state=None, episode_start=None, deterministic=False, action_masks=None)
        -> (action, None)
    learner.save(path);  Reinforce.load(path, env=env) -> learner

The policy is any :class:`skills.policies.TorchPolicy` (softmax over features, MLP,
Gaussian); ``mask`` (``bool[n]``) is accepted by the categorical ones only.
Experience is recorded as :class:`options.core.transition.Transition` (``d = γ``, 0 at
termination) and returns come from the shared :func:`options.core.values.discounted_returns`.

* :class:`Reinforce` — per batch of ``episodes_per_update`` episodes
  ``∇J ≈ (1/E) Σ_episodes Σ_t ∇log π(a_t|s_t)·(G_t − b(s_t))`` with ``G_t = Σ_k γ^k r_{t+k}``
  (the γ^t factor of the exact gradient is dropped, as is usual); ``baseline`` is
  any value estimator with ``value(obs)`` and ``update(transition)`` — the shared
  :mod:`options.core.values` estimators (e.g. ``MonteCarlo(Linear(features, n), alpha=0.01)``)
  or :class:`TorchCritic`.  Without a baseline ``b = 0``.  A batch cut short by the
  end of ``learn`` (budget or callback) is updated on as it is.  Options
  (:class:`ReinforceConfig`): normalised advantages, the value a truncated return ends
  with, a decaying step, an entropy bonus, gradient clipping.
* :class:`ActorCritic` — one-step: ``δ = r + d·V(s') − V(s)``, actor
  ``θ += α·δ·∇log π(a|s)``, critic updated on the same transition.
* :class:`PPO` — clipped surrogate ``min(ρA, clip(ρ, 1±ε)A)``, GAE
  ``A_t = δ_t + γλ(1 − end_t)A_{t+1}``, value loss ``(V(s_t) − (A_t + V_old(s_t)))²/2``
  and entropy bonus, gradient norm clipped to ``max_grad_norm``, ``n_epochs`` of
  minibatches (advantages normalised per minibatch) on rollouts of ``n_steps`` steps
  (an episode may span rollouts within one ``learn`` call).  The last rollout of a
  ``learn`` call ends where the budget is spent or the callback stops, and the update
  runs on that shorter batch, so no half-episode is carried into the next call.

``learn`` runs the one primitive-level loop, :class:`options.core.rollout.PrimitiveLoop`
(REINFORCE learns per episode, actor-critic per step, PPO per rollout), and spends
``total_steps`` steps or ``total_episodes`` episodes, whichever
comes first (:class:`options.core.protocol.Budget`); the step budget is exact: the episode
in which it runs out is cut there (``truncated``, and a truncated step still
bootstraps through ``d = γ``).  Each call starts a fresh episode; the world is reset
with ``reset(seed=seed)`` on the learner's first episode and ``reset(seed=None)``
after.  Each episode's statistics (:func:`options.core.protocol.episode_stats`: ``steps`` =
``decisions``, ``return`` = ``Σ_t γ^t r_t``, ``success`` = terminated, ``truncated``, and
the extra ``reward_sum`` = ``Σ_t r_t``, the undiscounted return) accumulate in
``learner.episode_stats``; ``callback(stats)`` returning ``False`` (only ``False``)
stops ``learn`` after that episode, whose experience has been learned from.

``save`` writes the :mod:`options.core.checkpoint` format (never pickle): the config, the
policy's ``state_dict`` and sampler state, the Adam/SGD state, the critic or baseline
(:class:`TorchCritic`: network and Adam state; an :mod:`options.core.values` estimator: its
own checkpoint, embedded), and through the protocol base the learner's generator (PPO's
minibatch order), counters and statistics — a loaded learner predicts and continues
learning identically.  ``load`` takes ``env=``, ``features=`` for a ``Linear``
estimator, and ``baseline=`` / ``critic=`` for one that is plain code (it replaces the
saved one when given).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from torch import nn

from worlds.validation import declare_fields

from options.core.protocol import Budget, Callback, Learner, load_optimizer_state, optimizer_state
from options.core.rollout import PrimitiveLoop
from options.core.transition import Transition
from options.core.values import discounted_returns

from .critics import TorchCritic, estimator_from_state, estimator_state
from .policies import GaussianPolicy, MLPPolicy, SoftmaxPolicy, TorchPolicy

POLICIES: dict[str, type[TorchPolicy]] = {c.kind: c for c in (MLPPolicy, SoftmaxPolicy, GaussianPolicy)}


def _tensor(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=float), dtype=torch.float64)


def _make_optimizer(params, name: str, lr: float) -> torch.optim.Optimizer:
    if name == "adam":
        return torch.optim.Adam(params, lr=lr)
    if name == "sgd":
        return torch.optim.SGD(params, lr=lr)
    raise ValueError(f"optimizer must be 'adam' or 'sgd', got {name!r}")


class _PolicyGradient(Learner):
    """Shared: acting in the :class:`~options.core.rollout.PrimitiveLoop`, ``predict``, ``_get_state``/``_from_state``."""

    kind = "pg"
    version = 2
    estimator_names: ClassVar[tuple[str, ...]] = ()
    """The constructor keywords holding value estimators (saved with :func:`skills.critics.estimator_state`)."""

    cfg: Any
    optimizer: torch.optim.Optimizer

    def __init__(self, env: Any, policy: TorchPolicy, gamma: float, seed: int | None):
        if not isinstance(policy, TorchPolicy):
            raise ValueError(f"policy must be a skills.policies.TorchPolicy, got {type(policy).__name__}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        self._init_protocol(seed)
        self.env, self.policy, self.gamma = env, policy, float(gamma)
        if seed is not None:
            policy.seed_(seed)

    # ------------------------------------------------------------------ acting
    def _predict(self, observation: Any, state: Any, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[Any, None]:
        """``(action, None)``: the policy's mode (or a sample) at ``observation``, among the actions ``mask`` allows."""
        return self.policy.act(observation, deterministic=deterministic, mask=mask), None

    def _act(self, obs: Any) -> tuple[Any, torch.Tensor]:
        """``(action, sample)``: the policy's sample at ``obs`` (the world's action, and the tensor it came from)."""
        with torch.no_grad():
            a = self.policy.sample(_tensor(obs)[None])[0]
        return self.policy.to_action(a), a

    def _loop(self, env: Any, total_steps: int | None, total_episodes: int | None, callback: Callback | None,
              progress_bar: bool, **hooks: Any) -> PrimitiveLoop:
        """The :class:`~options.core.rollout.PrimitiveLoop` of one ``learn`` call on ``env``, acting by :meth:`_act`."""
        budget = Budget(total_steps, total_episodes)
        self.env = env
        return PrimitiveLoop(self, env, self.gamma, budget, self._act, callback=callback, progress_bar=progress_bar,
                             **hooks)

    # ------------------------------------------------------------------ save / load
    def _config(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.cfg).items()}

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        config: dict[str, Any] = {"learner": self._config(), "policy_kind": self.policy.kind,
                                  "policy": self.policy.config()}
        arrays = {f"policy/{k}": v for k, v in self.policy.state_arrays().items()}
        config["optimizer"], opt_arrays = optimizer_state(self.optimizer, "optimizer")
        arrays.update(opt_arrays)
        for name in self.estimator_names:
            config[name], est_arrays = estimator_state(getattr(self, name), name)
            arrays.update(est_arrays)
        return config, arrays

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], env: Any = None,
                    features: Any = None, **code: Any) -> _PolicyGradient:
        policy = POLICIES[config["policy_kind"]].from_config(config["policy"])
        extra = {name: estimator_from_state(config[name], arrays, name, code.pop(name, None), features)
                 for name in cls.estimator_names}
        if code:
            raise TypeError(f"{cls.__name__}.load got unexpected keywords {sorted(code)}")
        learner = cls(env, policy, **config["learner"], **extra)
        policy.load_state_arrays({k[len("policy/"):]: v for k, v in arrays.items() if k.startswith("policy/")})
        load_optimizer_state(learner.optimizer, config["optimizer"], arrays, "optimizer")
        return learner


@declare_fields()
@dataclass
class ReinforceConfig:
    """:class:`Reinforce`'s settings; the defaults are plain REINFORCE (one episode per update, fixed step)."""

    gamma: float = 0.99
    lr: float = 1e-2
    optimizer: str = "adam"
    episodes_per_update: int = 1
    normalize_advantages: bool = False
    """Standardise the batch's advantages to mean 0, standard deviation 1."""
    ent_coef: float = 0.0
    """Weight ``β`` of the entropy bonus: the loss gets ``−β·Σ_t H(π(·|s_t))`` / number of episodes."""
    max_grad_norm: float | None = None
    """Clip the policy gradient's global norm to this (``None``: no clipping)."""
    lr_decay: float = 1.0
    """Step-size schedule: after every update ``α ← α·lr_decay`` (1: a fixed step)."""
    truncation_value: float | Literal["baseline"] | None = None
    """What a truncated episode's return ends with: ``G_T = 0`` (``None``), the baseline's value
    ``b(s_T)`` (``"baseline"``) or a number ``v`` (e.g. ``1/(1 − γ)`` where every step pays 1)."""


class Reinforce(_PolicyGradient):
    """REINFORCE, optionally with a value baseline (see the module docstring) and the settings of
    :class:`ReinforceConfig`, all off by default:

    * ``normalize_advantages`` — the batch's ``G_t − b(s_t)`` standardised to mean 0, std 1;
    * ``truncation_value`` — what a return cut by a time limit ends with: ``G_T = v`` (a
      number, e.g. ``1/(1 − γ)`` where every step pays 1 and a good policy runs for ever)
      or ``G_T = b(s_T)`` (``"baseline"``) instead of 0, as a truncation is not a
      termination (partial-episode bootstrapping: Pardo, Tavakoli, Levdik & Kormushev
      2018, "Time Limits in Reinforcement Learning");
    * ``lr_decay`` — the step after ``k`` updates is ``α·lr_decay^k``;
    * ``ent_coef`` — the loss gets ``−β·Σ_t H(π(·|s_t))`` / episodes (an entropy bonus);
    * ``max_grad_norm`` — the gradient's global norm is clipped to it before the step.

    On CartPole-v1 (500-step limit) normalised advantages with ``truncation_value = 1/(1 − γ)``
    are what keep REINFORCE at the cap, and a step decay cuts the slow seeds
    (:func:`skillworks.experiments.course.cartpole`): with ``G_T = 0`` the last ~100 steps of
    a perfect episode get negative normalised advantages and each update pushes the policy
    away from the actions that balanced the pole; with ``G_T = 1/(1 − γ)`` every return of a
    perfect episode is equal and its normalised advantages vanish.
    """

    kind = "pg.reinforce"
    estimator_names = ("baseline",)

    def __init__(self, env: Any, policy: TorchPolicy, gamma: float = 0.99, lr: float = 1e-2,
                 optimizer: str = "adam", episodes_per_update: int = 1, normalize_advantages: bool = False,
                 baseline: Any = None, seed: int | None = None, *, ent_coef: float = 0.0,
                 max_grad_norm: float | None = None, lr_decay: float = 1.0,
                 truncation_value: float | Literal["baseline"] | None = None):
        super().__init__(env, policy, gamma, seed)
        if int(episodes_per_update) < 1:
            raise ValueError(f"episodes_per_update must be ≥ 1, got {episodes_per_update}")
        if not float(ent_coef) >= 0.0:
            raise ValueError(f"ent_coef must be ≥ 0, got {ent_coef}")
        if max_grad_norm is not None and not float(max_grad_norm) > 0.0:
            raise ValueError(f"max_grad_norm must be > 0 or None, got {max_grad_norm}")
        if not 0.0 < float(lr_decay) <= 1.0:
            raise ValueError(f"lr_decay must lie in (0, 1], got {lr_decay}")
        if truncation_value is not None and not (isinstance(truncation_value, str) and truncation_value == "baseline"):
            if (isinstance(truncation_value, bool) or not isinstance(truncation_value, (int, float))
                    or not np.isfinite(truncation_value)):
                raise ValueError(f"truncation_value must be None, 'baseline' or a finite number, "
                                 f"got {truncation_value!r}")
            truncation_value = float(truncation_value)
        self.cfg = ReinforceConfig(float(gamma), float(lr), optimizer, int(episodes_per_update),
                                   bool(normalize_advantages), float(ent_coef),
                                   None if max_grad_norm is None else float(max_grad_norm), float(lr_decay),
                                   truncation_value)
        if baseline is not None and not (hasattr(baseline, "value") and hasattr(baseline, "update")):
            raise ValueError("baseline must offer value(obs) and update(transition) (an options.core.values estimator)")
        if truncation_value == "baseline" and baseline is None:
            raise ValueError("truncation_value='baseline' needs a baseline (its value ends a truncated return)")
        self.baseline = baseline
        self.optimizer = _make_optimizer(policy.parameters(), optimizer, self.cfg.lr)

    def loss(self, episodes: list[list[Transition]]) -> torch.Tensor:
        """``−Σ_episodes Σ_t log π(a_t|s_t)·(G_t − b(s_t))`` / number of episodes (baseline learns here)."""
        obs, actions, adv = [], [], []
        for ep in episodes:
            g = discounted_returns(ep, bootstrap=self._tail(ep[-1]))
            b = np.zeros(len(ep))
            if self.baseline is not None:
                b = np.array([self.baseline.value(t.obs) for t in ep])
                for t in ep:
                    self.baseline.update(t)
            obs.extend(t.obs for t in ep)
            actions.extend(t.action for t in ep)
            adv.append(g - b)
        a = torch.as_tensor(np.concatenate(adv))
        if self.cfg.normalize_advantages and a.numel() > 1:
            a = (a - a.mean()) / (a.std() + 1e-8)
        dist = self.policy.distribution(_tensor(np.asarray(obs)))
        logp = dist.log_prob(_tensor(np.asarray(actions)))
        loss = -(logp * a).sum() / len(episodes)
        if self.cfg.ent_coef > 0.0:
            loss = loss - self.cfg.ent_coef * dist.entropy().sum() / len(episodes)
        return loss

    def _tail(self, last: Transition) -> float:
        """``G_T``: 0 after termination, else ``cfg.truncation_value`` (``b(s_T)`` for ``"baseline"``)."""
        v = self.cfg.truncation_value
        if v is None or last.terminated or not last.truncated:
            return 0.0
        return float(self.baseline.value(last.next_obs)) if v == "baseline" else v

    def _update(self, episodes: list[list[Transition]]) -> None:
        loss = self.loss(episodes)
        self.optimizer.zero_grad()
        loss.backward()
        if self.cfg.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(list(self.policy.parameters()), self.cfg.max_grad_norm)
        self.optimizer.step()
        if self.cfg.lr_decay < 1.0:
            for group in self.optimizer.param_groups:
                group["lr"] *= self.cfg.lr_decay

    def learn(self, env: Any, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> Reinforce:
        """Sample episodes on ``env`` and update every ``episodes_per_update`` of them (see the module docstring)."""
        batch: list[list[Transition]] = []

        def on_episode(episode: list[Transition], stats: dict[str, Any]) -> None:
            batch.append(episode)
            if len(batch) == self.cfg.episodes_per_update or loop.budget.spent:
                self._update(batch)
                batch.clear()

        with self._loop(env, total_steps, total_episodes, callback, progress_bar, on_episode=on_episode) as loop:
            loop.run()
        if batch:                                   # cut short by the callback
            self._update(batch)
        return self


@declare_fields()
@dataclass
class ActorCriticConfig:
    gamma: float = 0.99
    lr: float = 1e-3
    optimizer: str = "adam"


class ActorCritic(_PolicyGradient):
    """One-step actor-critic: ``δ = r + d·V(s') − V(s)``; ``θ += α·I·δ·∇log π`` with ``I = 1``; critic TD(0)."""

    kind = "pg.actor_critic"
    estimator_names = ("critic",)

    def __init__(self, env: Any, policy: TorchPolicy, gamma: float = 0.99, lr: float = 1e-3,
                 optimizer: str = "adam", critic: Any = None, seed: int | None = None):
        super().__init__(env, policy, gamma, seed)
        self.cfg = ActorCriticConfig(float(gamma), float(lr), optimizer)
        if critic is None:
            critic = TorchCritic(int(np.prod(env.observation_space.shape)), seed=seed)
        if not (hasattr(critic, "value") and hasattr(critic, "update")):
            raise ValueError("critic must offer value(obs) and update(transition) (a TorchCritic or "
                             "an options.core.values estimator)")
        self.critic = critic
        self.optimizer = _make_optimizer(policy.parameters(), optimizer, self.cfg.lr)

    def _learn_step(self, t: Transition, a: torch.Tensor) -> None:
        v_next = self.critic.value(t.next_obs) if t.discount > 0 else 0.0
        delta = t.reward + t.discount * v_next - self.critic.value(t.obs)
        self.critic.update(t)
        loss = -self.policy.distribution(_tensor(t.obs)[None]).log_prob(a[None])[0] * delta
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()

    def learn(self, env: Any, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> ActorCritic:
        """Learn on ``env`` after every step (see the module docstring)."""
        with self._loop(env, total_steps, total_episodes, callback, progress_bar, on_step=self._learn_step) as loop:
            loop.run()
        return self


@declare_fields()
@dataclass
class PPOConfig:
    gamma: float = 0.99
    gae_lambda: float = 0.95
    lr: float = 3e-4
    n_steps: int = 1024
    batch_size: int = 64
    n_epochs: int = 10
    clip_range: float = 0.2
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    critic_hidden: tuple[int, ...] = (64, 64)


class PPO(_PolicyGradient):
    """PPO with clipped ratio and GAE (see the module docstring); the critic is a :class:`TorchCritic`.

    Minibatch orders are drawn from the learner's generator ``self.rng``.
    """

    kind = "pg.ppo"
    estimator_names = ("critic",)

    def __init__(self, env: Any, policy: TorchPolicy, gamma: float = 0.99, gae_lambda: float = 0.95,
                 lr: float = 3e-4, n_steps: int = 1024, batch_size: int = 64, n_epochs: int = 10,
                 clip_range: float = 0.2, vf_coef: float = 0.5, ent_coef: float = 0.0, max_grad_norm: float = 0.5,
                 critic_hidden: Sequence[int] = (64, 64), critic: TorchCritic | None = None,
                 seed: int | None = None):
        super().__init__(env, policy, gamma, seed)
        self.cfg = PPOConfig(float(gamma), float(gae_lambda), float(lr), int(n_steps), int(batch_size),
                             int(n_epochs), float(clip_range), float(vf_coef), float(ent_coef),
                             float(max_grad_norm), tuple(int(h) for h in critic_hidden))
        if self.cfg.n_steps < 1 or self.cfg.batch_size < 1 or self.cfg.n_epochs < 1:
            raise ValueError(f"n_steps, batch_size and n_epochs must be ≥ 1, got {n_steps}, {batch_size}, {n_epochs}")
        if critic is not None and not isinstance(critic, TorchCritic):
            raise ValueError(f"PPO's critic must be a TorchCritic, got {type(critic).__name__}")
        self.critic = critic if critic is not None else TorchCritic(
            int(np.prod(env.observation_space.shape)), self.cfg.critic_hidden, seed=seed)
        self.params = list(policy.parameters()) + list(self.critic.net.parameters())
        self.optimizer = torch.optim.Adam(self.params, lr=self.cfg.lr)

    @staticmethod
    def gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray, discounts: np.ndarray,
            ends: np.ndarray, lam: float) -> np.ndarray:
        """``A_t = δ_t + γλ(1 − end_t)A_{t+1}``, ``δ_t = r_t + d_t·V(s_{t+1}) − V(s_t)`` (``d_t = γ``, 0 if terminated).

        ``ends`` marks the last step of each episode (terminated or truncated); a truncated
        step still bootstraps through ``d_t``.  ``discounts[t]·λ`` is the trace decay.
        """
        adv = np.zeros(len(rewards))
        last = 0.0
        for t in range(len(rewards) - 1, -1, -1):
            delta = rewards[t] + discounts[t] * next_values[t] - values[t]
            gamma = discounts[t] if discounts[t] > 0 else 0.0
            last = delta + gamma * lam * (0.0 if ends[t] else last)
            adv[t] = last
        return adv

    def _update(self, batch: dict[str, np.ndarray]) -> None:
        obs, nxt = _tensor(batch["obs"]), _tensor(batch["next_obs"])
        actions = torch.as_tensor(batch["actions"])
        with torch.no_grad():
            values = self.critic.values(obs).numpy()
            next_values = self.critic.values(nxt).numpy()
            old_logp = self.policy.distribution(obs).log_prob(actions)
        adv = self.gae(batch["rewards"], values, next_values, batch["discounts"], batch["ends"], self.cfg.gae_lambda)
        returns = torch.as_tensor(adv + values)
        adv_t = torch.as_tensor(adv)
        n = len(adv)
        for _ in range(self.cfg.n_epochs):
            order = self.rng.permutation(n)
            for start in range(0, n, self.cfg.batch_size):
                idx = torch.as_tensor(order[start:start + self.cfg.batch_size])
                a = adv_t[idx]
                a = (a - a.mean()) / (a.std() + 1e-8) if len(idx) > 1 else a
                dist = self.policy.distribution(obs[idx])
                ratio = torch.exp(dist.log_prob(actions[idx]) - old_logp[idx])
                eps = self.cfg.clip_range
                pg_loss = -torch.min(ratio * a, torch.clamp(ratio, 1 - eps, 1 + eps) * a).mean()
                v_loss = 0.5 * ((self.critic.values(obs[idx]) - returns[idx]) ** 2).mean()
                loss = pg_loss + self.cfg.vf_coef * v_loss - self.cfg.ent_coef * dist.entropy().mean()
                self.optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(self.params, self.cfg.max_grad_norm)
                self.optimizer.step()

    def learn(self, env: Any, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> PPO:
        """Collect rollouts of ``n_steps`` on ``env`` and update on each (see the module docstring).

        An episode left open by one rollout goes on in the next; the last rollout ends where the budget is
        spent or the callback stops (both at an episode's end).
        """
        rows: dict[str, list] = {k: [] for k in ("obs", "actions", "rewards", "discounts", "ends", "next_obs")}

        def on_step(t: Transition, a: torch.Tensor) -> None:
            for key, value in (("obs", np.asarray(t.obs, dtype=float)), ("actions", a.numpy()),
                               ("rewards", t.reward), ("discounts", t.discount), ("ends", t.done),
                               ("next_obs", np.asarray(t.next_obs, dtype=float))):
                rows[key].append(value)

        with self._loop(env, total_steps, total_episodes, callback, progress_bar, on_step=on_step) as loop:
            while not loop.finished:
                loop.run(self.cfg.n_steps)
                self._update({k: np.array(v) for k, v in rows.items()})
                for v in rows.values():
                    v.clear()
        return self


__all__ = ["Reinforce", "ReinforceConfig", "ActorCritic", "PPO", "TorchCritic", "POLICIES"]
