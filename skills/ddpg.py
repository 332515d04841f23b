"""DDPG: deep deterministic policy gradient for continuous (``Box``) actions, under the learner protocol.

Lillicrap et al. 2016, "Continuous control with deep reinforcement learning" (ICLR):
an actor ``μ(s)`` and a critic ``Q(s, a)``, each with a slowly following target copy
``μ'``, ``Q'``, trained off-policy from a replay buffer::

    critic:  minimise  (1/N) Σ_i (Q(s_i, a_i) − y_i)²,   y_i = r_i + γ·(1 − terminated_i)·Q'(s'_i, μ'(s'_i))
    actor:   minimise  −(1/N) Σ_i Q(s_i, μ(s_i))          (the deterministic policy gradient)
    targets: θ' ← τ·θ + (1 − τ)·θ'                         (Polyak averaging, after every update)

Only a *terminated* step (the world's own end) stops the bootstrap; a *truncated* one
(a time limit, or the step budget of ``learn`` running out) still bootstraps through
``Q'(s', μ'(s'))``, as its next state is not terminal (Pardo et al. 2018, "Time Limits
in Reinforcement Learning").

Actions.  The actor's last layer is ``tanh``, so ``μ(s) ∈ [−1, 1]^d``; the critic and the
replay buffer see actions in that unit box, and the world gets the affine image
``a = low + (u + 1)·(high − low)/2`` in the ``Box`` bounds (the bounds must be finite).
Exploration adds noise in the unit box and clips to it: ``u = clip(μ(s) + ε, −1, 1)``,
i.e. the world's action is clipped to exactly its ``Box`` bounds and never beyond.
``ε`` is Gaussian ``N(0, σ²)`` (``noise="normal"``) or Ornstein–Uhlenbeck
``x ← x − θ·x·dt + σ·√dt·N(0, 1)`` reset to 0 at every episode start (``noise="ou"``;
Uhlenbeck & Ornstein 1930, "On the theory of the Brownian motion", as used by Lillicrap
et al.).  The first ``learning_starts`` steps of the learner's life take uniform random
actions and do not learn; after each later step one update runs on a minibatch of
``batch_size`` rows drawn uniformly (with replacement) from the stored rows.  Networks:
ReLU MLPs of ``hidden`` sizes (float32), the critic's input is ``[s, u]``; Adam with
``learning_rate`` for both.

Defaults are the rl-baselines3-zoo hyper-parameters for DDPG on ``Pendulum-v1``
(``hyperparams/ddpg.yml``: lr 1e-3, buffer 200 000, γ = 0.98, τ = 0.005, Gaussian σ = 0.1,
nets 400-300; batch 256, stable-baselines3's default) except ``learning_starts`` = 1000
(the zoo's 10 000 assumes its 20 000-step budget).

Protocol (:mod:`options.core.protocol`): ``learn`` runs the one primitive-level loop
(:class:`options.core.rollout.PrimitiveLoop`), learning after every step, and spends
exactly ``total_steps`` steps (the episode in which it runs out is cut, ``truncated``)
or ``total_episodes`` episodes; each
call starts a fresh episode, the first of the learner's life with ``reset(seed=seed)``.
Per-episode statistics: ``steps`` = ``decisions``, ``return`` = ``Σ_t γ^t r_t``,
``success`` = terminated, ``truncated``, and ``reward_sum`` = ``Σ_t r_t``.  ``predict``
refuses any ``mask`` (continuous actions).  All randomness after construction (warm-up
actions, noise, minibatches) comes from the learner's generator ``self.rng``.  ``save``
writes the networks, their targets, both Adam states, the stored replay rows and the
noise state, so a loaded learner predicts and continues learning identically.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, fields
from types import SimpleNamespace
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from worlds.validation import LIMITS, check_table, declare, declare_fields, integer

from options.core import checkpoint
from options.core.protocol import Budget, Callback, Learner, load_optimizer_state, optimizer_state
from options.core.rollout import PrimitiveLoop
from options.core.transition import Transition
from options.core.checks import check_count, check_gamma, check_natural, check_positive

from .policies import mlp

__all__ = ["DDPG", "DDPGConfig", "ReplayBuffer", "soft_update"]

NOISES = ("normal", "ou")


@declare_fields()
@dataclass
class DDPGConfig:
    """DDPG's hyper-parameters (see the module docstring); a bad value raises ``ValueError`` naming it."""

    learning_rate: float = 1e-3
    buffer_size: int = 200_000
    learning_starts: int = 1000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.98
    noise: str = "normal"
    noise_sigma: float = 0.1
    ou_theta: float = 0.15
    ou_dt: float = 1e-2
    hidden: tuple[int, ...] = (400, 300)

    def __post_init__(self):
        self.learning_rate = check_positive(self.learning_rate, "learning_rate")
        self.buffer_size = check_count(self.buffer_size, "buffer_size", optional=False)
        self.learning_starts = check_natural(self.learning_starts, "learning_starts")
        self.batch_size = check_count(self.batch_size, "batch_size", optional=False)
        self.tau = check_gamma(self.tau, "tau")  # a discount's range, (0, 1]
        self.gamma = check_gamma(self.gamma)
        if self.noise not in NOISES:
            raise ValueError(f"noise must be one of {NOISES}, got {self.noise!r}")
        self.noise_sigma = check_positive(self.noise_sigma, "noise_sigma", allow_zero=True)
        self.ou_theta = check_positive(self.ou_theta, "ou_theta")
        self.ou_dt = check_positive(self.ou_dt, "ou_dt")
        if isinstance(self.hidden, (str, bytes)) or not hasattr(self.hidden, "__len__") or len(self.hidden) < 1:
            raise ValueError(f"hidden must be a non-empty sequence of positive integers, got {self.hidden!r}")
        self.hidden = tuple(check_count(h, "hidden sizes", optional=False) for h in self.hidden)


class ReplayBuffer:
    """A numpy ring buffer of ``capacity`` transitions ``(s, u, r, s', terminated)`` (float32 rows).

    Row ``pos`` is written next; once full, the oldest row is overwritten.  :meth:`sample`
    draws row indices uniformly from the ``len(self)`` stored rows only.
    """

    KEYS = ("obs", "actions", "rewards", "next_obs", "terminated")

    @declare(capacity=integer(ge=1, le=LIMITS["table"]), obs_dim=integer(ge=1, le=LIMITS["width"]),
             act_dim=integer(ge=1, le=LIMITS["width"]))
    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        check_table(capacity, 2 * obs_dim + act_dim + 2, "ReplayBuffer")
        self.capacity, self.obs_dim, self.act_dim = capacity, obs_dim, act_dim
        self.obs = np.zeros((self.capacity, self.obs_dim), np.float32)
        self.actions = np.zeros((self.capacity, self.act_dim), np.float32)
        self.rewards = np.zeros(self.capacity, np.float32)
        self.next_obs = np.zeros((self.capacity, self.obs_dim), np.float32)
        self.terminated = np.zeros(self.capacity, np.float32)
        self.pos, self.size = 0, 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: Any, action: Any, reward: float, next_obs: Any, terminated: bool) -> None:
        """Store one transition in row ``pos`` and advance ``pos`` (wrapping at ``capacity``)."""
        i = self.pos
        self.obs[i] = np.asarray(obs, np.float32).reshape(self.obs_dim)
        self.actions[i] = np.asarray(action, np.float32).reshape(self.act_dim)
        self.rewards[i] = reward
        self.next_obs[i] = np.asarray(next_obs, np.float32).reshape(self.obs_dim)
        self.terminated[i] = float(bool(terminated))
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """``n`` rows drawn uniformly with replacement from the stored rows, as arrays keyed by :data:`KEYS`."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=check_count(n, "n", optional=False))
        return {k: getattr(self, k)[idx] for k in self.KEYS}

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """``(config, arrays)``: ``pos``, ``size`` and the stored rows (the first ``size`` rows)."""
        return ({"pos": self.pos, "size": self.size},
                {f"buffer/{k}": getattr(self, k)[:self.size].copy() for k in self.KEYS})

    def load_state(self, config: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Inverse of :meth:`state`; a row count or shape that does not fit raises ``CheckpointError``."""
        size = checkpoint.size(config, "size", self.capacity, 0)
        pos = checkpoint.size(config, "pos", self.capacity - 1, 0)
        if pos != size % self.capacity and size != self.capacity:
            raise checkpoint.CheckpointError(f"buffer pos {pos} does not fit size {size}")
        widths = {"obs": (self.obs_dim,), "actions": (self.act_dim,), "next_obs": (self.obs_dim,)}
        for k in self.KEYS:
            getattr(self, k)[:size] = checkpoint.table(arrays, f"buffer/{k}", (size, *widths.get(k, ())),
                                                       dtype=np.float32)
        self.pos, self.size = pos, size


def soft_update(source: nn.Module, target: nn.Module, tau: float) -> None:
    """Polyak averaging in place: ``θ' ← τ·θ + (1 − τ)·θ'`` for every parameter pair."""
    with torch.no_grad():
        for p, q in zip(source.parameters(), target.parameters()):
            q.mul_(1.0 - tau).add_(p, alpha=tau)


class _Critic(nn.Module):
    """``Q(s, u)``: an MLP over the concatenation ``[s, u]``."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = mlp([obs_dim + act_dim, *hidden, 1], "relu").float()

    def forward(self, obs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, u], dim=-1))[..., 0]


def _check_spaces(env: Any) -> tuple[spaces.Box, spaces.Box]:
    obs_space, act_space = getattr(env, "observation_space", None), getattr(env, "action_space", None)
    if not isinstance(obs_space, spaces.Box):
        raise ValueError(f"DDPG needs a Box observation space, got {obs_space!r}")
    if not isinstance(act_space, spaces.Box) or not (np.all(np.isfinite(act_space.low))
                                                     and np.all(np.isfinite(act_space.high))):
        raise ValueError(f"DDPG needs a Box action space with finite bounds, got {act_space!r}")
    return obs_space, act_space


class DDPG(Learner):
    """DDPG (see the module docstring): ``DDPG(env, config=None, seed=None, **overrides)``.

    ``env`` gives the spaces (a ``Box`` observation space, a ``Box`` action space with
    finite bounds); ``overrides`` replace fields of ``config`` (a :class:`DDPGConfig`).
    """

    kind = "ddpg"
    version = 1

    def __init__(self, env: Any, config: DDPGConfig | None = None, seed: int | None = None, **overrides: Any):
        if config is not None and not isinstance(config, DDPGConfig):
            raise TypeError(f"config must be a DDPGConfig or None, got {type(config).__name__}")
        unknown = set(overrides) - {f.name for f in fields(DDPGConfig)}
        if unknown:
            raise TypeError(f"DDPG got unexpected keywords {sorted(unknown)}")
        self.cfg = DDPGConfig(**(asdict(config or DDPGConfig()) | overrides))
        self._init_protocol(seed)
        self.env = env
        obs_space, act_space = _check_spaces(env)
        self.obs_shape = tuple(obs_space.shape)
        self.obs_dim, self.act_dim = int(np.prod(self.obs_shape)), int(np.prod(act_space.shape))
        self.action_space = act_space
        self.low = np.asarray(act_space.low, np.float64).reshape(-1)
        self.high = np.asarray(act_space.high, np.float64).reshape(-1)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.rng.integers(2**31)))
            self.actor = nn.Sequential(mlp([self.obs_dim, *self.cfg.hidden, self.act_dim], "relu").float(),
                                       nn.Tanh())
            self.critic = _Critic(self.obs_dim, self.act_dim, self.cfg.hidden)
        self.actor_target, self.critic_target = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        for p in (*self.actor_target.parameters(), *self.critic_target.parameters()):
            p.requires_grad_(False)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=self.cfg.learning_rate)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=self.cfg.learning_rate)
        self.buffer = ReplayBuffer(self.cfg.buffer_size, self.obs_dim, self.act_dim)
        self.ou_state = np.zeros(self.act_dim)

    # ------------------------------------------------------------------ actions
    def to_env(self, u: np.ndarray) -> np.ndarray:
        """The world's action for unit-box actions ``u``: ``low + (u + 1)·(high − low)/2``, in the ``Box`` dtype.

        ``u`` outside [−1, 1] raises ``ValueError``; the final clip to the bounds only
        removes floating-point rounding.
        """
        u = np.asarray(u, np.float64)
        if not np.all(np.abs(u) <= 1.0):
            raise ValueError(f"unit-box action must lie in [-1, 1], got {u!r}")
        a = np.clip(self.low + (u + 1.0) * 0.5 * (self.high - self.low), self.low, self.high)
        return a.reshape(*u.shape[:-1], *self.action_space.shape).astype(self.action_space.dtype)

    def _obs_batch(self, obs: Any) -> tuple[torch.Tensor, bool]:
        o = np.asarray(obs, np.float32)
        if not np.all(np.isfinite(o)):
            raise ValueError(f"obs must be finite, got {obs!r}")
        if o.shape == self.obs_shape:
            return torch.from_numpy(o.reshape(1, self.obs_dim)), True
        if o.ndim == len(self.obs_shape) + 1 and o.shape[1:] == self.obs_shape:
            return torch.from_numpy(o.reshape(len(o), self.obs_dim)), False
        raise ValueError(f"obs must have shape {self.obs_shape} or (n, *{self.obs_shape}), got {o.shape}")

    def _mu(self, obs: Any) -> tuple[np.ndarray, bool]:
        x, single = self._obs_batch(obs)
        with torch.no_grad():
            return self.actor(x).numpy().astype(np.float64), single

    def noise(self) -> np.ndarray:
        """One draw of exploration noise ε (unit-box units): Gaussian, or the next Ornstein–Uhlenbeck state."""
        c = self.cfg
        if c.noise == "ou":
            self.ou_state = (self.ou_state - c.ou_theta * self.ou_state * c.ou_dt
                             + c.noise_sigma * math.sqrt(c.ou_dt) * self.rng.standard_normal(self.act_dim))
            return self.ou_state.copy()
        return c.noise_sigma * self.rng.standard_normal(self.act_dim)

    batched_predict = True

    def _predict(self, observation: Any, state: Any, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[np.ndarray, None]:
        """``(action, None)``: ``μ(s)`` mapped to the ``Box`` bounds, or ``clip(μ(s) + N(0, σ²), −1, 1)`` mapped.

        ``observation`` is one observation (action of the action space's shape) or a batch
        (one action per row).  The noise of ``deterministic=False`` is Gaussian with the
        configured ``noise_sigma`` (drawn from ``self.rng``) whatever ``noise`` is.
        """
        if mask is not None:
            raise ValueError(f"DDPG's actions are continuous and cannot be masked: mask must be None, got {mask!r}")
        u, single = self._mu(observation)
        if not deterministic:
            u = np.clip(u + self.cfg.noise_sigma * self.rng.standard_normal(u.shape), -1.0, 1.0)
        a = self.to_env(u)
        return (a[0] if single else a), None

    # ------------------------------------------------------------------ learning
    def targets(self, rewards: Any, next_obs: Any, terminated: Any) -> np.ndarray:
        """The critic's regression targets ``y = r + γ·(1 − terminated)·Q'(s', μ'(s'))`` for a batch."""
        r = torch.as_tensor(np.asarray(rewards, np.float32))
        term = torch.as_tensor(np.asarray(terminated, np.float32))
        with torch.no_grad():
            return self._targets(r, self._obs_batch(next_obs)[0], term).numpy()

    def _targets(self, r: torch.Tensor, nxt: torch.Tensor, term: torch.Tensor) -> torch.Tensor:
        return r + self.cfg.gamma * (1.0 - term) * self.critic_target(nxt, self.actor_target(nxt))

    def train_step(self, batch: dict[str, np.ndarray]) -> tuple[float, float]:
        """One update on ``batch`` (a :meth:`ReplayBuffer.sample`): critic, actor, then both targets.

        Returns ``(critic loss, actor loss)`` before the step.
        """
        obs, u, r, nxt, term = (torch.from_numpy(batch[k]) for k in ReplayBuffer.KEYS)
        with torch.no_grad():
            y = self._targets(r, nxt, term)
        critic_loss = ((self.critic(obs, u) - y) ** 2).mean()
        self.critic_optimizer.zero_grad()
        critic_loss.backward()
        self.critic_optimizer.step()
        actor_loss = -self.critic(obs, self.actor(obs)).mean()
        self.actor_optimizer.zero_grad()
        actor_loss.backward()
        self.actor_optimizer.step()
        soft_update(self.critic, self.critic_target, self.cfg.tau)
        soft_update(self.actor, self.actor_target, self.cfg.tau)
        return float(critic_loss.detach()), float(actor_loss.detach())

    def learn(self, env: Any, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> DDPG:
        """Act, store and learn on ``env`` until the budget is spent or ``callback`` returns ``False``."""
        budget = Budget(total_steps, total_episodes)
        obs_space, act_space = _check_spaces(env)
        if tuple(obs_space.shape) != self.obs_shape or act_space.shape != self.action_space.shape or not (
                np.array_equal(np.reshape(act_space.low, -1), self.low)
                and np.array_equal(np.reshape(act_space.high, -1), self.high)):
            raise ValueError(f"env has observation shape {obs_space.shape} and actions {act_space}; this DDPG "
                             f"was built for {self.obs_shape} and {self.action_space}")
        self.env = env
        c = self.cfg

        def act(obs: Any) -> tuple[np.ndarray, None]:
            """Uniform in the unit box for the first ``learning_starts`` steps of life, then ``clip(μ(s) + ε)``."""
            if loop.episode_steps == 0:
                self.ou_state = np.zeros(self.act_dim)
            if loop.timesteps < c.learning_starts:
                return self.rng.uniform(-1.0, 1.0, self.act_dim), None
            return np.clip(self._mu(obs)[0][0] + self.noise(), -1.0, 1.0), None

        def on_step(t: Transition, _: None) -> None:
            """Store the step; past the warm-up, one update on a minibatch."""
            self.buffer.add(t.obs, t.action, t.reward, t.next_obs, t.terminated)
            if loop.timesteps > c.learning_starts:
                self.train_step(self.buffer.sample(c.batch_size, self.rng))

        with PrimitiveLoop(self, env, c.gamma, budget, act, to_env=self.to_env, on_step=on_step,
                           callback=callback, progress_bar=progress_bar) as loop:
            loop.run()
        return self

    # ------------------------------------------------------------------ save / load
    NETS = ("actor", "critic", "actor_target", "critic_target")

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        learner = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.cfg).items()}
        config: dict[str, Any] = {"learner": learner, "obs_shape": list(self.obs_shape), "obs_dim": self.obs_dim,
                                  "act_shape": list(self.action_space.shape), "act_dim": self.act_dim,
                                  "act_dtype": str(self.action_space.dtype),
                                  "low": self.low.tolist(), "high": self.high.tolist()}
        arrays = {f"{name}/{k}": v.detach().numpy().copy()
                  for name in self.NETS for k, v in getattr(self, name).state_dict().items()}
        for name in ("actor_optimizer", "critic_optimizer"):
            config[name], opt_arrays = optimizer_state(getattr(self, name), name)
            arrays.update(opt_arrays)
        config["buffer"], buffer_arrays = self.buffer.state()
        arrays.update(buffer_arrays)
        arrays["noise/ou_state"] = self.ou_state.copy()
        return config, arrays

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], env: Any = None) -> DDPG:
        learner_cfg = dict(config["learner"])
        width = 2 * checkpoint.size(config, "obs_dim") + checkpoint.size(config, "act_dim") + 2
        capacity = checkpoint.size(learner_cfg, "buffer_size", checkpoint.MAX_ELEMENTS // width)
        if env is None:
            obs_shape, act_shape = tuple(config["obs_shape"]), tuple(config["act_shape"])
            if config["act_dtype"] not in ("float16", "float32", "float64"):
                raise checkpoint.CheckpointError(f"act_dtype must name a float dtype, got {config['act_dtype']!r:.60}")
            dtype = np.dtype(config["act_dtype"])
            low = np.asarray(config["low"], dtype).reshape(act_shape)
            high = np.asarray(config["high"], dtype).reshape(act_shape)
            env = SimpleNamespace(observation_space=spaces.Box(-np.inf, np.inf, obs_shape, np.float64),
                                  action_space=spaces.Box(low, high, act_shape, dtype))
        learner = cls(env, DDPGConfig(**learner_cfg | {"buffer_size": capacity}))
        if (learner.obs_dim, learner.act_dim) != (config["obs_dim"], config["act_dim"]):
            raise checkpoint.CheckpointError(f"env has obs_dim {learner.obs_dim}, act_dim {learner.act_dim}; the "
                                             f"checkpoint {config['obs_dim']}, {config['act_dim']}")
        for name in cls.NETS:
            net = getattr(learner, name)
            net.load_state_dict({k: torch.from_numpy(checkpoint.table(arrays, f"{name}/{k}", tuple(v.shape),
                                                                      dtype=np.float32))
                                 for k, v in net.state_dict().items()})
        for name in ("actor_optimizer", "critic_optimizer"):
            load_optimizer_state(getattr(learner, name), config[name], arrays, name)
        learner.buffer.load_state(config["buffer"], arrays)
        learner.ou_state = checkpoint.table(arrays, "noise/ou_state", (learner.act_dim,))
        return learner
