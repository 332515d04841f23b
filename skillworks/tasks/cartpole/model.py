"""The cart-pole learned from its episodes: a multi-output GP on state changes, and particle rollouts on it.

**Features.**  The world's state ``s = (x, ẋ, θ, θ̇)`` has an unwrapped angle; the model sees it
through :func:`features`, ``φ(s) = (x, ẋ, θ̇, sin θ, cos θ)``, in which ``θ`` and ``θ + 2π`` are one
state (as PILCO's toolbox augments its state with ``sin θ`` and ``cos θ``).

**Dynamics model** (:func:`fit_dynamics`).  One GP per state coordinate,
:meth:`skills.dynamics.GPModel.fit_regression` with inputs ``(φ(s), a)`` (``a ∈ [−1, 1]`` the
action, the force over 10 N) and targets the changes ``Δs = s' − s`` (Deisenroth & Rasmussen
2011), hyper-parameters by marginal likelihood.  The next state is ``s' = s + Δs``.

**Particle rollouts** (:func:`expected_cost`).  The expected cost of a policy ``π`` over the
horizon ``T`` from the start distribution, estimated with ``P`` particles and common random
numbers (as Black-DROPS and MC-PILCO, Amadio et al. 2022, estimate it)::

    s₀⁽ⁱ⁾ = ε₀⁽ⁱ⁾,   a_t⁽ⁱ⁾ = π(s_t⁽ⁱ⁾, t),   s_{t+1}⁽ⁱ⁾ = s_t⁽ⁱ⁾ + μ(φ(s_t⁽ⁱ⁾), a_t⁽ⁱ⁾) + σ(·) ⊙ ε_{t+1}⁽ⁱ⁾
    Ĵ(π) = (1/P) Σ_i Σ_{t=1..T} c(s_t⁽ⁱ⁾)

with ``μ``, ``σ²`` the GP's posterior mean and predictive variance (latent plus noise), the noises
``ε`` drawn once (:func:`common_noise`) and shared by every policy compared, so that ``Ĵ`` is a
deterministic function of the policy (differentiable too, through ``μ``, ``σ`` and a torch
policy).  The model's uncertainty enters through ``σ``: a policy that leads into regions without
data sees its particles spread and its saturating cost rise.  ``c`` is the world's cost
:func:`worlds.cartpole_swingup.cost`, written in torch in :func:`tip_cost`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from options.core.checks import check_count, check_positive
from skills.dynamics import GPModel, check_transitions
from worlds.cartpole_swingup import COST_WIDTH, POLE_LENGTH


def features(states: Any) -> Any:
    """``(x, ẋ, θ, θ̇) ↦ (x, ẋ, θ̇, sin θ, cos θ)`` on the last axis, for numpy arrays or torch tensors."""
    if isinstance(states, torch.Tensor):
        return torch.stack([states[..., 0], states[..., 1], states[..., 3], torch.sin(states[..., 2]),
                            torch.cos(states[..., 2])], dim=-1)
    s = np.asarray(states, dtype=float)
    if s.shape[-1:] != (4,):
        raise ValueError(f"states must have a last axis of size 4 (x, ẋ, θ, θ̇), got shape {s.shape}")
    return np.stack([s[..., 0], s[..., 1], s[..., 3], np.sin(s[..., 2]), np.cos(s[..., 2])], axis=-1)


def fit_dynamics(states: Any, actions: Any, next_states: Any, iterations: int = 50,
                 min_noise: float = 1e-4) -> GPModel:
    """A :class:`~skills.dynamics.GPModel` per state coordinate on ``(φ(s), a) ↦ s' − s`` (the module)."""
    s, a, s2 = check_transitions(states, actions, next_states)
    if s.shape[1] != 4 or a.shape[1] != 1:
        raise ValueError(f"cart-pole transitions have 4 state and 1 action columns, got {s.shape[1]} and {a.shape[1]}")
    gp = GPModel(iterations=check_count(iterations, "iterations", optional=False),
                 min_noise=check_positive(min_noise, "min_noise"))
    return gp.fit_regression(np.concatenate([features(s), a], axis=1), s2 - s)


def model_step(gp: GPModel, states: torch.Tensor, actions: torch.Tensor,
               noise: torch.Tensor | None = None) -> torch.Tensor:
    """``s + μ(φ(s), a) + σ ⊙ noise`` for states ``(P, 4)``, actions ``(P, 1)`` (``noise`` ``(P, 4)``; none: the mean)."""
    mean, var = gp.posterior_torch(torch.cat([features(states), actions], dim=1), noise=True)
    step = states + mean
    return step if noise is None else step + torch.sqrt(var + 1e-12) * noise


def tip_cost(states: torch.Tensor, pole_length: float = POLE_LENGTH,
             widths: tuple[float, ...] = (COST_WIDTH,)) -> torch.Tensor:
    """The mean over ``widths`` of ``1 − exp(−d²/(2σ_c²))``, ``d² = (x + l sin θ)² + (l + l cos θ)²``,
    of states ``(…, 4)`` (torch); the default is the world's cost."""
    x, th = states[..., 0], states[..., 2]
    d2 = (x + pole_length * torch.sin(th)) ** 2 + (pole_length + pole_length * torch.cos(th)) ** 2
    return sum(1.0 - torch.exp(-d2 / (2 * w ** 2)) for w in widths) / len(widths)


def common_noise(particles: int, horizon: int, init_std: float, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The fixed draws of :func:`expected_cost`: starts ``(P, 4)`` ``~ N(0, init_std²)`` and step noises ``(T, P, 4)``."""
    gen = torch.Generator().manual_seed(int(seed))
    p = check_count(particles, "particles", optional=False)
    T = check_count(horizon, "horizon", optional=False)
    starts = check_positive(init_std, "init_std", allow_zero=True) * torch.randn(p, 4, generator=gen,
                                                                                 dtype=torch.float64)
    return starts, torch.randn(T, p, 4, generator=gen, dtype=torch.float64)


def expected_cost(gp: GPModel, policy: Callable[[torch.Tensor, int], torch.Tensor], starts: torch.Tensor,
                  noise: torch.Tensor, pole_length: float = POLE_LENGTH,
                  widths: tuple[float, ...] = (COST_WIDTH,)) -> torch.Tensor:
    """``Ĵ(π)`` of the module for ``policy(states (P, 4), t) -> actions (P, 1)``: the particles' mean summed
    saturating cost over ``len(noise)`` steps (differentiable); ``widths`` as in :func:`tip_cost`."""
    s, total = starts, torch.zeros((), dtype=torch.float64)
    for t, eps in enumerate(noise):
        s = model_step(gp, s, policy(s, t), eps)
        total = total + tip_cost(s, pole_length, widths).mean()
    return total
