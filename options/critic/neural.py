"""Option-critic in torch (Bacon, Harb & Precup 2017) for 1-D ``Box`` observations and ``Discrete`` actions.

The equations of :mod:`options.critic.theory` and :mod:`options.critic.tabular`
with a small MLP: features ``φ(s) = MLP(s)``, heads ``Q_Ω(s, ·) ∈ R^m``,
``β(s, ·) = σ(·) ∈ (0, 1)^m`` and logits ``ℓ(s) ∈ R^{m×A}``, with
``π(a|s, ω) = softmax(ℓ(s)[ω] / T)_a`` (masked as in :func:`~options.critic.theory.boltzmann`).
``Q_U(s, ω, a)`` is estimated by the one-step target ``g`` itself (its
expectation given ``s, ω, a``).  Online, one Adam update per primitive step
``s, ω, a → r, s′`` (an :class:`options.core.transition.Transition` with discount
``d = γ``, or 0 when the episode terminated), on the losses (``sg`` = stop-gradient)::

    g      = r + d · sg[(1 − β(s′, ω)) Q_Ω(s′, ω) + β(s′, ω) (max_ω′ Q_Ω(s′, ω′) − η)]
    critic = ½ (g − Q_Ω(s, ω))²
    actor  = −log π(a|s, ω) · sg[g − Q_Ω(s, ω)] − λ_H H(π(·|s, ω))    (Q_U estimated by g, baseline Q_Ω)
    term   = 1[not terminated] β(s′, ω) · sg[Q_Ω(s′, ω) − max_ω′ Q_Ω(s′, ω′) + ξ + η]

so the termination gradient is ``∂β(s′, ω) (Q_Ω(s′, ω) − V_Ω(s′) + ξ + η)`` at ``s′``
with ``V_Ω = max`` as in the tabular case: ``ξ`` (``termination_reg``) is Bacon et al.
2017's termination regulariser, ``η`` (``deliberation_cost``, default 0) the deliberation
cost of Harb, Bacon, Klissarov & Precup 2018 ("When waiting is not an option: learning
options with a deliberation cost"; A2OC's ``A(s′, ω) + η``), a cost charged on each
termination and so also in the critic's target, ``λ_H`` (``entropy_reg``) the entropy
weight.  After the update the running option ends with probability ``β(s′, ω)`` and a new one
is drawn ε-greedily on ``Q_Ω(s′, ·)``.

Episodes: each starts with ``env.reset(seed=self.next_reset_seed())`` — the
learner's seed for its first episode ever, ``None`` afterwards, so the env
continues its own generator (a learner loaded with a copy of the env taken at
save time continues identically).  Options, terminations and actions are drawn
from the learner's generator ``self.rng``.  An episode ends when the env
terminates (``success``), or is cut (``truncated``) by the env, by ``max_steps``
or by ``learn``'s step budget.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from worlds.validation import declare_fields

from ..core import checkpoint
from ..core.checks import check_positive
from ..core.protocol import (Budget, Callback, Learner, check_mask, episode_stats, load_optimizer_state,
                             optimizer_state)
from ..core.transition import Transition
from .checks import check_option, check_shared
from .theory import boltzmann

__all__ = ["TorchOptionCriticConfig", "TorchOptionCritic"]


@declare_fields()
@dataclass
class TorchOptionCriticConfig:
    """Hyper-parameters of :class:`TorchOptionCritic` (``λ_H`` = ``entropy_reg``, ``ξ`` = ``termination_reg``,
    ``η`` = ``deliberation_cost``; equations in the module docstring)."""

    n_options: int = 4
    hidden: tuple[int, ...] = (64, 64)
    gamma: float = 0.99
    lr: float = 1e-3
    epsilon: float = 0.05
    temperature: float = 1.0
    termination_reg: float = 0.01
    entropy_reg: float = 0.01
    deliberation_cost: float = 0.0
    max_steps: int = 1000
    seed: int | None = None

    def __post_init__(self):
        check_shared(self)
        self.hidden = tuple(int(h) for h in self.hidden)
        if any(h < 1 for h in self.hidden):
            raise ValueError(f"hidden layer sizes must be positive, got {self.hidden!r}")
        check_positive(self.lr, "lr")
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


def _spaces(env: Any) -> tuple[int, int]:
    """``(obs_dim, n_actions)`` of an env with a 1-D ``Box`` observation and ``Discrete`` action space."""
    obs_space, act_space = env.observation_space, env.action_space
    if getattr(obs_space, "shape", None) is None or len(obs_space.shape) != 1:
        raise ValueError(f"observation space must be a 1-D Box, got {obs_space}")
    if not hasattr(act_space, "n"):
        raise ValueError(f"action space must be Discrete, got {act_space}")
    return int(obs_space.shape[0]), int(act_space.n)


class TorchOptionCritic(Learner):
    """Option-critic with an MLP for ``Box`` observations and ``Discrete`` actions (module docstring).

    The network's initial weights come from a torch seed drawn from ``self.rng``
    (the global torch generator is left as it was).  ``save`` writes the network
    and the Adam state, so a loaded learner predicts and continues learning identically.
    """

    kind = "learner.option_critic_torch"
    version = 2

    def __init__(self, env: Any, config: TorchOptionCriticConfig | None = None, **kwargs: Any):
        if config is not None and kwargs:
            raise TypeError("pass either a config or keyword arguments, not both")
        self.config = config if config is not None else TorchOptionCriticConfig(**kwargs)
        self.obs_dim, self.n_actions = _spaces(env)
        self.env = env
        self._init_protocol(self.config.seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.rng.integers(2**31)))
            self.net = _OptionCriticNet(self.obs_dim, self.n_actions, self.config.n_options, self.config.hidden)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=self.config.lr)

    def set_env(self, env: Any) -> None:
        """Use ``env`` (same observation size and number of actions) from now on; ``ValueError`` otherwise."""
        if _spaces(env) != (self.obs_dim, self.n_actions):
            raise ValueError(f"env has {_spaces(env)} (observation size, actions), the learner "
                             f"{(self.obs_dim, self.n_actions)}")
        self.env = env

    def _tensor(self, obs) -> torch.Tensor:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(self.obs_dim))
        if not torch.isfinite(x).all():
            raise ValueError(f"observation has non-finite entries: {obs!r}")
        return x

    def _choose(self, q: torch.Tensor, greedy: bool = False) -> int:
        if not greedy and self.rng.random() < self.config.epsilon:
            return int(self.rng.integers(self.config.n_options))
        return int(torch.argmax(q))

    def _sample(self, p: np.ndarray) -> int:
        return int(min(np.searchsorted(np.cumsum(p), self.rng.random(), side="right"), len(p) - 1))

    def _predict(self, observation: Any, state: int | None, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[int, int]:
        """``(action, option)`` as the tabular option-critic's ``predict``.

        Deterministic: greedy option, terminate iff ``β ≥ 1/2``, most probable (allowed) action.
        """
        m = self.config.n_options
        check_option(state, m)
        mask = check_mask(mask, self.n_actions, nonempty=True)
        with torch.no_grad():
            q, beta, logits = self.net(self._tensor(observation))
        if state is None or (
                float(beta[state]) >= 0.5 if deterministic else self.rng.random() < float(beta[state])):
            state = self._choose(q, greedy=deterministic)
        p = boltzmann(logits[state].numpy(), self.config.temperature, mask)
        return (int(np.argmax(p)) if deterministic else self._sample(p)), int(state)

    def learn(self, env: Any, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> TorchOptionCritic:
        """Online option-critic on ``env`` (via :meth:`set_env`) until the budget is spent; returns ``self``.

        Statistics and callback as :meth:`options.critic.tabular.TabularOptionCritic.learn`
        (``success`` = the env terminated; ``truncated`` = cut by the env, ``max_steps`` or ``total_steps``).
        """
        budget = Budget(total_steps, total_episodes)
        self.set_env(env)
        cfg, net, opt = self.config, self.net, self.optimizer
        with budget.progress_bar(progress_bar, "option-critic (torch)") as bar:
            while not budget.spent:
                left = budget.steps_left
                limit = cfg.max_steps if left is None else min(cfg.max_steps, left)
                obs, _ = self.env.reset(seed=self.next_reset_seed())
                x = self._tensor(obs)
                q, beta, logits = net(x)
                o = self._choose(q.detach())
                steps, ret, disc, switches = 0, 0.0, 1.0, 0
                while True:
                    logp = torch.log_softmax(logits[o] / cfg.temperature, dim=-1)
                    a = self._sample(logp.detach().exp().numpy().astype(float))
                    obs2, r, terminated, truncated, _ = self.env.step(a)
                    steps += 1
                    t = Transition.step(obs, a, r, obs2, cfg.gamma, terminated,
                                        (truncated or steps >= limit) and not terminated)
                    ret += disc * t.reward
                    disc *= cfg.gamma
                    x2 = self._tensor(t.next_obs)
                    q2, beta2, _ = net(x2)
                    with torch.no_grad():
                        u2 = (1.0 - beta2[o]) * q2[o] + beta2[o] * (q2.max() - cfg.deliberation_cost)
                        g = t.reward + t.discount * u2
                        adv = g - q[o]
                        term_adv = q2[o] - q2.max() + cfg.termination_reg + cfg.deliberation_cost
                    entropy = -(logp.exp() * logp).sum()
                    loss = (0.5 * (g - q[o]) ** 2 - logp[a] * adv - cfg.entropy_reg * entropy
                            + (0.0 if t.terminated else 1.0) * beta2[o] * term_adv)
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    if t.done:
                        break
                    obs = t.next_obs
                    q, beta, logits = net(x2)
                    if self.rng.random() < float(beta[o].detach()):
                        switches += 1
                        o = self._choose(q.detach())
                budget.advance(bar, steps)
                stats = episode_stats(steps, 1 + switches, ret, t.terminated, t.truncated, switches=switches)
                if self.record_episode(stats, callback):
                    break
        return self

    # -- persistence (options.core.protocol.Learner.save / load)
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        opt_config, opt_arrays = optimizer_state(self.optimizer)
        config = asdict(self.config) | {"hidden": list(self.config.hidden), "obs_dim": self.obs_dim,
                                        "n_actions": self.n_actions, "optimizer": opt_config}
        arrays = {f"net.{k}": v.detach().cpu().numpy().copy() for k, v in self.net.state_dict().items()}
        return config, arrays | opt_arrays

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], *,
                    env: Any) -> TorchOptionCritic:
        config = dict(config)
        obs_dim, n_actions, opt_config = config.pop("obs_dim"), config.pop("n_actions"), config.pop("optimizer")
        learner = cls(env, TorchOptionCriticConfig(**config))
        if (learner.obs_dim, learner.n_actions) != (obs_dim, n_actions):
            raise ValueError(f"network for {obs_dim} observations × {n_actions} actions, "
                             f"env has {learner.obs_dim} × {learner.n_actions}")
        learner.net.load_state_dict({k[4:]: torch.from_numpy(checkpoint.table(arrays, k, None, dtype=v.dtype))
                                     for k, v in arrays.items() if k.startswith("net.")})
        load_optimizer_state(learner.optimizer, opt_config, arrays)
        return learner

