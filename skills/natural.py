"""Natural policy gradients of categorical policies: the Fisher, NPG and the episodic natural actor-critic.

For a categorical policy ``π(a|s) = softmax(ℓ(s))_a`` whose logits ``ℓ`` depend on the
parameters ``θ`` (:class:`skills.policies.SoftmaxPolicy`: ``ℓ_a(s) = θ_a·ψ(s)``, or an
:class:`~skills.policies.MLPPolicy`), the score of a step is

    ∇_θ log π(a|s) = ∇_θ ℓ_a(s) − Σ_u π(u|s) ∇_θ ℓ_u(s)

(:func:`score_functions`, from the forward-mode Jacobian of the logits).  With the
finite-horizon objective ``J(θ) = E[Σ_t γ^t r_t]`` the policy gradient and the Fisher
information weight each step by ``γ^t``, i.e. by the discounted state visitation
``d(s) = Σ_t γ^t P(s_t = s)`` (Sutton, McAllester, Singh & Mansour 2000, "Policy gradient
methods for reinforcement learning with function approximation"; Kakade 2002, "A natural
policy gradient")::

    ∇J = E[Σ_t γ^t ∇log π(a_t|s_t) G_t],   G_t = Σ_{k≥t} γ^{k−t} r_k
    F  = E[Σ_t γ^t ∇log π(a_t|s_t) ∇log π(a_t|s_t)ᵀ]

and the natural gradient is ``F⁻¹∇J`` (Amari 1998, "Natural gradient works efficiently in
learning").  A softmax's Fisher is singular (adding one vector to every ``θ_a`` leaves
``π`` unchanged) and ``∇J`` lies in its range, so ``ridge = 0`` takes the minimum-norm
solution ``F⁺∇J`` and ``ridge = λ > 0`` solves ``(F + λI)x = ∇J`` (:func:`natural_direction`).

* :class:`NaturalPolicyGradient` — per batch of episodes with weights ``w_e`` (``1/E``):
  ``ĝ = Σ_e w_e Σ_t γ^t ∇log π(a_t|s_t)(G_t − b_t)`` with ``b_t`` the batch's weighted
  mean of ``G_t`` (a state-free baseline: for ``E`` equally weighted episodes
  ``E[ĝ] = (1 − 1/E)∇J``, a rescaling of the step), ``F̂ = Σ_e w_e Σ_t γ^t ψ_tψ_tᵀ``, and
  ``θ ← θ + α·(F̂ + λI)⁻¹ĝ`` (:func:`npg_direction`).
* :class:`EpisodicNAC` — Peters & Schaal 2008, "Natural Actor-Critic" (Neurocomputing 71),
  episodic NAC: the least-squares fit of the episode returns ``R_e = Σ_t γ^t r_t`` on the
  summed compatible features ``φ_e = Σ_t γ^t ∇log π(a_t|s_t)`` and a constant,
  ``min_{w,J} Σ_e w_e (R_e − φ_eᵀw − J)² + λ|w|²`` (:func:`enac_direction`); ``θ ← θ + α·w``.
  With ``γ = 1`` the exact (expected) fit is ``w = F⁻¹∇J``: ``E[φ] = 0``, the cross terms
  ``E[ψ_t ψ_kᵀ]`` (``t ≠ k``) vanish, and ``E[φR] = ∇J``.  With ``γ < 1`` the same argument
  gives the natural gradient under the visitation ``Σ_t γ^{2t} P(s_t = s)`` (the features
  and the returns each carry ``γ^t``), which differs from ``F⁻¹∇J`` unless the
  compatible approximation of the advantage is exact.

Both are :class:`options.core.protocol.Learner` s: ``learn`` samples episodes in the one
primitive-level loop (:class:`options.core.rollout.PrimitiveLoop`) with the policy's generator
and updates every ``episodes_per_update`` of them (a batch cut short by the budget or the
callback is updated on as it is); ``predict(observation, action_masks=mask)`` is the
policy's mode or a sample; the statistics are those of :mod:`skills.gradients`
(``return`` = ``Σ_t γ^t r_t``, plus ``reward_sum`` = ``Σ_t r_t``).  ``save`` writes the
configuration, the policy's parameters and its sampler state; ``load(path, env=env)``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.func import functional_call, jacfwd

from worlds.validation import LIMITS, check_fields, declare_fields, integer, real

from options.core.protocol import Budget, Callback, Learner
from options.core.rollout import PrimitiveLoop
from options.core.transition import Transition
from options.core.checks import check_gamma, check_positive
from options.core.values import discounted_returns

from .gradients import POLICIES
from .policies import TorchPolicy

__all__ = ["Episode", "check_categorical", "score_functions", "fisher_matrix", "natural_direction", "npg_direction",
           "enac_direction", "NaturalPolicyGradient", "EpisodicNAC"]


@dataclass
class Episode:
    """One sampled episode: ``obs (T, …)``, ``actions (T,)`` (indices) and ``rewards (T,)``."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray

    def __post_init__(self):
        self.obs = np.asarray(self.obs, dtype=float)
        self.actions = np.asarray(self.actions)
        self.rewards = np.asarray(self.rewards, dtype=float)
        n = len(self.rewards)
        if n == 0 or self.rewards.ndim != 1 or len(self.obs) != n or self.actions.shape != (n,):
            raise ValueError(f"an Episode needs T ≥ 1 observations, actions (T,) and rewards (T,), got shapes "
                             f"{self.obs.shape}, {self.actions.shape}, {self.rewards.shape}")


def check_categorical(policy: Any) -> TorchPolicy:
    """``policy`` if it is a categorical :class:`~skills.policies.TorchPolicy` (one with ``logits``), else TypeError."""
    if not isinstance(policy, TorchPolicy) or not callable(getattr(policy, "logits", None)):
        raise TypeError(f"policy must be a categorical skills.policies.TorchPolicy (with logits), "
                        f"got {type(policy).__name__}")
    return policy


class _Logits(nn.Module):
    """``policy.logits`` as a module holding ``policy.net``, so ``functional_call`` can substitute its parameters."""

    def __init__(self, policy: TorchPolicy):
        super().__init__()
        self.net = policy.net
        self.logits = policy.logits

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.logits(obs)


def score_functions(policy: TorchPolicy, obs: Any, actions: Any) -> np.ndarray:
    """``(N, P)``: row ``i`` is ``∇_θ log π(a_i|s_i) = ∇ℓ_{a_i}(s_i) − Σ_u π(u|s_i)∇ℓ_u(s_i)``.

    ``θ`` is the policy's parameter vector in the order of
    :meth:`~skills.policies.TorchPolicy.get_params`; the Jacobian of the logits is taken in
    forward mode (one pass per parameter).
    """
    policy = check_categorical(policy)
    o = torch.as_tensor(np.asarray(obs, dtype=float), dtype=torch.float64)
    a = np.asarray(actions)
    if a.ndim != 1 or len(a) != len(o) or a.dtype.kind not in "iu":
        raise ValueError(f"actions must be {len(o)} integer indices, got shape {a.shape} of dtype {a.dtype}")
    if len(a) and not (0 <= a.min() and a.max() < policy.n_actions):
        raise ValueError(f"actions must lie in [0, {policy.n_actions}), got values in [{a.min()}, {a.max()}]")
    module = _Logits(policy)
    names = [f"net.{n}" for n, _ in policy.net.named_parameters()]
    shapes = [p.shape for p in policy.net.parameters()]
    sizes = [p.numel() for p in policy.net.parameters()]
    theta = torch.as_tensor(policy.get_params(), dtype=torch.float64)

    def logits(flat: torch.Tensor) -> torch.Tensor:
        parts = torch.split(flat, sizes)
        return functional_call(module, {n: p.reshape(s) for n, p, s in zip(names, parts, shapes)}, (o,))

    with torch.no_grad(), warnings.catch_warnings():
        # torch's forward-mode AD scripts its decompositions on first use and warns that scripting is deprecated
        warnings.filterwarnings("ignore", "`torch.jit.script` is deprecated", DeprecationWarning)
        jac = jacfwd(logits)(theta).numpy()                      # (N, A, P)
        probs = torch.softmax(logits(theta), dim=-1).numpy()     # (N, A)
    return jac[np.arange(len(a)), a] - np.einsum("na,nap->np", probs, jac)


def _check_ridge(ridge: Any) -> float:
    return check_positive(ridge, "ridge", allow_zero=True)


def fisher_matrix(scores: Any, weights: Any = None) -> np.ndarray:
    """``F̂ = Σ_i w_i ψ_i ψ_iᵀ`` of score rows ``ψ_i`` (``weights`` default ``1/N``)."""
    s = np.asarray(scores, dtype=float)
    if s.ndim != 2 or len(s) == 0:
        raise ValueError(f"scores must be a non-empty (N, P) array, got shape {s.shape}")
    w = np.full(len(s), 1.0 / len(s)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(s),) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights must be {len(s)} finite numbers ≥ 0, got shape {w.shape}")
    return (s * w[:, None]).T @ s


def natural_direction(fisher: Any, gradient: Any, ridge: float = 0.0) -> np.ndarray:
    """``x`` with ``(F + λI)x = g``; for ``λ = 0`` the minimum-norm least-squares solution ``F⁺g``."""
    F, g = np.asarray(fisher, dtype=float), np.asarray(gradient, dtype=float)
    if F.ndim != 2 or F.shape[0] != F.shape[1] or g.shape != (F.shape[0],):
        raise ValueError(f"fisher must be (P, P) and gradient (P,), got shapes {F.shape} and {g.shape}")
    if not (np.all(np.isfinite(F)) and np.all(np.isfinite(g))):
        raise ValueError("fisher and gradient must be finite")
    lam = _check_ridge(ridge)
    if lam == 0.0:
        return np.linalg.lstsq(F, g, rcond=None)[0]
    return np.linalg.solve(F + lam * np.eye(len(g)), g)


def _episode_weights(n: int, weights: Any) -> np.ndarray:
    if n == 0:
        raise ValueError("episodes must hold at least one Episode")
    if weights is None:
        return np.full(n, 1.0 / n)
    w = np.asarray(weights, dtype=float)
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"weights must be {n} finite numbers ≥ 0 with a positive sum, got {weights!r:.80}")
    return w / w.sum()


def _stacked_scores(policy: TorchPolicy, episodes: Sequence[Episode], gamma: float):
    """Every step's score, ``γ^t`` and episode index, in one batched Jacobian."""
    if any(not isinstance(e, Episode) for e in episodes):
        raise TypeError("episodes must be skills.natural.Episode objects")
    scores = score_functions(policy, np.concatenate([e.obs for e in episodes]),
                             np.concatenate([e.actions for e in episodes]))
    disc = np.concatenate([gamma ** np.arange(len(e.rewards)) for e in episodes])
    which = np.repeat(np.arange(len(episodes)), [len(e.rewards) for e in episodes])
    return scores, disc, which


def npg_direction(policy: TorchPolicy, episodes: Sequence[Episode], gamma: float, ridge: float = 0.0,
                  weights: Any = None, baseline: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, ĝ, F̂)``: ``ĝ = Σ_e w_e Σ_t γ^t ψ_t (G_t − b_t)``, ``F̂ = Σ_e w_e Σ_t γ^t ψ_tψ_tᵀ``, ``(F̂ + λI)x = ĝ``.

    ``weights`` (normalised to sum 1; default equal) make the estimate exact when the
    episodes are every trajectory of a finite MDP weighted by its probability.  ``b_t`` is
    the weighted mean of ``G_t`` over the episodes that reach step ``t`` (0 without ``baseline``).
    """
    gamma = check_gamma(gamma)
    w = _episode_weights(len(episodes), weights)
    scores, disc, which = _stacked_scores(policy, episodes, gamma)
    returns = [discounted_returns(e.rewards, gamma) for e in episodes]
    steps = np.concatenate([np.arange(len(g)) for g in returns])
    g_all = np.concatenate(returns)
    if baseline:
        horizon = steps.max() + 1
        total = np.bincount(steps, weights=w[which] * g_all, minlength=horizon)
        mass = np.bincount(steps, weights=w[which], minlength=horizon)
        g_all = g_all - total[steps] / mass[steps]
    row = w[which] * disc
    grad = scores.T @ (row * g_all)
    F = fisher_matrix(scores, row)
    return natural_direction(F, grad, ridge), grad, F


def enac_direction(policy: TorchPolicy, episodes: Sequence[Episode], gamma: float, ridge: float = 0.0,
                   weights: Any = None) -> tuple[np.ndarray, float]:
    """``(w, J)`` minimising ``Σ_e w_e (R_e − φ_eᵀw − J)² + λ|w|²``, ``φ_e = Σ_t γ^t ψ_t``, ``R_e = Σ_t γ^t r_t``.

    Peters & Schaal 2008, "Natural Actor-Critic", episodic NAC; ``weights`` as in
    :func:`npg_direction`.  ``λ = 0`` takes the minimum-norm least-squares solution.
    """
    gamma = check_gamma(gamma)
    lam = _check_ridge(ridge)
    w = _episode_weights(len(episodes), weights)
    scores, disc, which = _stacked_scores(policy, episodes, gamma)
    phi = np.zeros((len(episodes), scores.shape[1]))
    np.add.at(phi, which, disc[:, None] * scores)
    R = np.array([np.sum(gamma ** np.arange(len(e.rewards)) * e.rewards) for e in episodes])
    A = np.hstack([phi, np.ones((len(episodes), 1))])
    if lam == 0.0:
        root = np.sqrt(w)[:, None]
        sol = np.linalg.lstsq(root * A, root[:, 0] * R, rcond=None)[0]
    else:
        reg = lam * np.eye(A.shape[1])
        reg[-1, -1] = 0.0
        sol = np.linalg.solve((A * w[:, None]).T @ A + reg, A.T @ (w * R))
    return sol[:-1], float(sol[-1])


# ---------------------------------------------------------------------- learners
@declare_fields(gamma=real(gt=0, le=1), lr=real(gt=0), episodes_per_update=integer(ge=1, le=LIMITS["size"]),
                ridge=real(ge=0))
@dataclass
class NaturalConfig:
    gamma: float = 0.99
    lr: float = 0.1
    episodes_per_update: int = 10
    ridge: float = 1e-3


@declare_fields()
@dataclass
class NaturalPGConfig(NaturalConfig):
    baseline: bool = True


class _NaturalLearner(Learner):
    """Shared: sampling episodes in the primitive loop, the update ``θ ← θ + α·direction``, ``predict``, save/load."""

    version = 1
    cfg: NaturalConfig

    def __init__(self, env: Any, policy: TorchPolicy, cfg: NaturalConfig, seed: int | None):
        self.policy = check_categorical(policy)
        check_fields(cfg)  # again: a config's fields may have been set after it was made
        self._init_protocol(seed)
        self.env, self.cfg = env, cfg
        if seed is not None:
            policy.seed_(seed)

    def direction(self, episodes: Sequence[Episode]) -> np.ndarray:
        """The update direction of a batch of episodes (the natural gradient estimate)."""
        raise NotImplementedError

    def _predict(self, observation: Any, state: Any, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[Any, None]:
        """``(action, None)``: the policy's mode (or a sample) at ``observation``, among the actions ``mask`` allows."""
        return self.policy.act(observation, deterministic=deterministic, mask=mask), None

    def _act(self, obs: Any) -> tuple[Any, None]:
        """``(action, None)``: the policy's sample at ``obs``."""
        with torch.no_grad():
            a = self.policy.sample(torch.as_tensor(np.asarray(obs, dtype=float), dtype=torch.float64)[None])[0]
        return self.policy.to_action(a), None

    def _update(self, batch: list[Episode]) -> None:
        self.policy.set_params(self.policy.get_params() + self.cfg.lr * self.direction(batch))

    def learn(self, env: Any, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> _NaturalLearner:
        """Sample episodes on ``env`` and update every ``episodes_per_update`` of them (see the module docstring)."""
        budget = Budget(total_steps, total_episodes)
        self.env = env
        batch: list[Episode] = []

        def on_episode(transitions: list[Transition], stats: dict[str, Any]) -> None:
            batch.append(Episode(np.array([np.asarray(t.obs, dtype=float) for t in transitions]),
                                 np.array([t.action for t in transitions]),
                                 np.array([t.reward for t in transitions])))
            if len(batch) == self.cfg.episodes_per_update or budget.spent:
                self._update(batch)
                batch.clear()

        with PrimitiveLoop(self, env, self.cfg.gamma, budget, self._act, on_episode=on_episode,
                           callback=callback, progress_bar=progress_bar) as loop:
            loop.run()
        if batch:                                   # cut short by the callback
            self._update(batch)
        return self

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        config = {"learner": asdict(self.cfg), "policy_kind": self.policy.kind, "policy": self.policy.config()}
        return config, {f"policy/{k}": v for k, v in self.policy.state_arrays().items()}

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], env: Any = None,
                    **code: Any) -> _NaturalLearner:
        if code:
            raise TypeError(f"{cls.__name__}.load got unexpected keywords {sorted(code)}")
        policy = POLICIES[config["policy_kind"]].from_config(config["policy"])
        learner = cls(env, policy, **config["learner"])
        policy.load_state_arrays({k[len("policy/"):]: v for k, v in arrays.items() if k.startswith("policy/")})
        return learner


class NaturalPolicyGradient(_NaturalLearner):
    """Natural policy gradient ``θ ← θ + α(F̂ + λI)⁻¹ĝ`` (Kakade 2002; see the module docstring)."""

    kind = "pg.natural"
    cfg: NaturalPGConfig

    def __init__(self, env: Any, policy: TorchPolicy, gamma: float = 0.99, lr: float = 0.1,
                 episodes_per_update: int = 10, ridge: float = 1e-3, baseline: bool = True,
                 seed: int | None = None):
        if not isinstance(baseline, (bool, np.bool_)):
            raise ValueError(f"baseline must be True or False, got {baseline!r}")
        super().__init__(env, policy, NaturalPGConfig(gamma, lr, episodes_per_update, ridge, bool(baseline)), seed)

    def direction(self, episodes: Sequence[Episode]) -> np.ndarray:
        return npg_direction(self.policy, episodes, self.cfg.gamma, self.cfg.ridge, baseline=self.cfg.baseline)[0]


class EpisodicNAC(_NaturalLearner):
    """Episodic natural actor-critic ``θ ← θ + α·w`` (Peters & Schaal 2008; see the module docstring)."""

    kind = "pg.enac"

    def __init__(self, env: Any, policy: TorchPolicy, gamma: float = 0.99, lr: float = 0.1,
                 episodes_per_update: int = 10, ridge: float = 1e-3, seed: int | None = None):
        super().__init__(env, policy, NaturalConfig(gamma, lr, episodes_per_update, ridge), seed)

    def direction(self, episodes: Sequence[Episode]) -> np.ndarray:
        return enac_direction(self.policy, episodes, self.cfg.gamma, self.cfg.ridge)[0]
