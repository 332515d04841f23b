"""Option-critic in exact form (Bacon, Harb & Precup 2017): parameterisations, values, gradient theorems, floors.

The agent runs ``m`` options at once, learnt end to end.  Option ``ω`` has a
Boltzmann intra-option policy and a sigmoid termination,

    π_θ(a | s, ω) = exp(θ[s, ω, a] / T) / Σ_b exp(θ[s, ω, b] / T)        (temperature T)
    β_ϑ(s, ω)     = σ(ϑ[s, ω]) = 1 / (1 + exp(−ϑ[s, ω])),

restricted by a mask ``M ⊆ A`` of allowed actions to
``π(a | s, ω) = 1[a ∈ M] exp(θ[s, ω, a] / T) / Σ_{b ∈ M} exp(θ[s, ω, b] / T)``.
Values (the augmented chain on state–option pairs, ``c(s′) = 0`` if ``s′`` is
terminal, else 1; ``π_Ω`` the policy over options):

    Q_Ω(s, ω)    = Σ_a π(a|s, ω) Q_U(s, ω, a)
    Q_U(s, ω, a) = r(s, a) + γ Σ_s′ P(s′|s, a) c(s′) U(ω, s′)
    U(ω, s′)     = (1 − β(s′, ω)) Q_Ω(s′, ω) + β(s′, ω) (V_Ω(s′) − η)
    V_Ω(s′)      = Σ_ω π_Ω(ω|s′) Q_Ω(s′, ω)

with ``η ≥ 0`` the deliberation cost (Harb, Bacon, Klissarov & Precup 2018, "When
waiting is not an option: learning options with a deliberation cost"): a cost ``η``
charged on every option termination (the first choice of an episode is free);
``η = 0`` is the plain option-critic.

Gradient theorems (objective ``J = Σ_s0 d0(s0) V_Ω(s0)``):

* intra-option policy gradient —
  ``∂J/∂θ = Σ_{s,ω} μ(s, ω) Σ_a ∂π(a|s, ω)/∂θ · Q_U(s, ω, a)`` with ``μ`` the
  discounted occupancy of the pairs ``(s_t, ω_t)`` (``μ = x0ᵀ(I − γM)⁻¹``,
  ``x0(s, ω) = d0(s) π_Ω(ω|s)``, ``M`` the pair-to-pair transition matrix);
  for the Boltzmann policy ``∂π(a)/∂θ[s, ω, b] = π(a)(1[a = b] − π(b)) / T``.
* termination gradient —
  ``∂J/∂ϑ = −Σ_{s′,ω} μ_U(s′, ω) · ∂β(s′, ω)/∂ϑ · (A_Ω(s′, ω) + η)``,
  ``A_Ω(s′, ω) = Q_Ω(s′, ω) − V_Ω(s′)`` (values with the cost), with ``μ_U`` the discounted occupancy
  of *arrivals* in ``s′`` with ``ω`` still running (before its termination is
  drawn), ``μ_U = γ x1ᵀ(I − γN)⁻¹``, ``x1`` the distribution of ``(s1, ω0)``.
  For the sigmoid ``∂β/∂ϑ = β(1 − β)``.

:func:`exact_option_values`, :func:`policy_gradient_theorem`,
:func:`termination_gradient_theorem` and :func:`exact_objective` compute these
exactly for a :class:`~options.models.TabularMDP` (the tests compare the
theorems to finite differences of :func:`exact_objective`).

The optimal floor of an env (:func:`mean_floor`) is ``Σ_s d0(s) T*(s)`` with
``T*(s) = 1 + min_a Σ_s′ P(s′|s, a) T*(s′)``, ``T*(goal) = 0`` (value iteration),
``d0`` from :func:`start_distribution`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..models import TabularMDP, min_expected_steps
from .checks import check_deliberation_cost

__all__ = [
    "ExactOptionValues", "boltzmann", "sigmoid", "exact_option_values", "exact_objective",
    "policy_gradient_theorem", "termination_gradient_theorem", "start_distribution", "mean_floor",
]


def boltzmann(theta: np.ndarray, temperature: float, mask: np.ndarray | None = None) -> np.ndarray:
    """``softmax(θ / T)`` over the last axis; with ``mask`` (``bool`` over that axis) the masked-out
    entries get probability 0 and the allowed ones ``exp(θ_a/T) / Σ_{b allowed} exp(θ_b/T)``."""
    z = np.asarray(theta, float) / temperature
    if mask is not None:
        z = np.where(mask, z, -np.inf)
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
                        pi_omega: np.ndarray, deliberation_cost: float = 0.0) -> ExactOptionValues:
    """Solve the augmented chain ``Q_Ω = r_π − γ η Σ_s′ P_π(s′|s, ω) c(s′) β(s′, ω) + γ M Q_Ω`` exactly
    (module docstring; ``η`` = ``deliberation_cost``, the expected cost of the termination at ``s′``)."""
    pi, beta, pi_omega = (np.asarray(x, float) for x in (pi, beta, pi_omega))
    n, m, A = _check_policies(mdp, pi, beta, pi_omega)
    eta = check_deliberation_cost(deliberation_cost)
    r = np.einsum("swa,sa->sw", pi, mdp.R)
    if eta:
        step = np.einsum("swa,sat->swt", pi, mdp.P) * (~mdp.terminal).astype(float)[None, None, :]
        r -= gamma * eta * np.einsum("swt,tw->sw", step, beta)
    r[mdp.terminal] = 0.0
    M = _pair_matrix(mdp, pi, beta, pi_omega)
    q = np.linalg.solve(np.eye(n * m) - gamma * M, r.reshape(-1)).reshape(n, m)
    v = (pi_omega * q).sum(axis=1)
    u = (1.0 - beta) * q + beta * (v[:, None] - eta)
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
                    pi_omega: np.ndarray, temperature: float, d0: np.ndarray | None = None,
                    deliberation_cost: float = 0.0) -> float:
    """``J = Σ_s d0(s) V_Ω(s)`` for Boltzmann ``π = softmax(θ/T)`` and ``β = σ(ϑ)`` (d0 uniform by default),
    with the deliberation cost ``η`` charged on every termination."""
    vals = exact_option_values(mdp, gamma, boltzmann(theta, temperature), sigmoid(vartheta), pi_omega,
                               deliberation_cost)
    return float(_start(mdp, d0) @ vals.v)


def policy_gradient_theorem(mdp: TabularMDP, gamma: float, theta: np.ndarray, vartheta: np.ndarray,
                            pi_omega: np.ndarray, temperature: float, d0: np.ndarray | None = None,
                            deliberation_cost: float = 0.0) -> np.ndarray:
    """``∂J/∂θ[s, ω, b] = μ(s, ω) π(b|s, ω) (Q_U(s, ω, b) − Q_Ω(s, ω)) / T`` from exact values (with the
    deliberation cost ``η``) and occupancies."""
    pi, beta = boltzmann(theta, temperature), sigmoid(vartheta)
    vals = exact_option_values(mdp, gamma, pi, beta, pi_omega, deliberation_cost)
    n, m, _ = pi.shape
    x0 = (_start(mdp, d0)[:, None] * pi_omega).reshape(-1)
    M = _pair_matrix(mdp, pi, beta, pi_omega)
    mu = np.linalg.solve((np.eye(n * m) - gamma * M).T, x0).reshape(n, m)
    return mu[:, :, None] * pi * (vals.q_u - vals.q_omega[:, :, None]) / temperature


def termination_gradient_theorem(mdp: TabularMDP, gamma: float, theta: np.ndarray, vartheta: np.ndarray,
                                 pi_omega: np.ndarray, temperature: float,
                                 d0: np.ndarray | None = None, deliberation_cost: float = 0.0) -> np.ndarray:
    """``∂J/∂ϑ[s′, ω] = −μ_U(s′, ω) β(1 − β)(s′, ω) (Q_Ω(s′, ω) − V_Ω(s′) + η)`` (arrival occupancy ``μ_U``,
    values with the deliberation cost ``η``; Harb et al. 2018, the ``A + η`` of the termination gradient)."""
    pi, beta = boltzmann(theta, temperature), sigmoid(vartheta)
    eta = check_deliberation_cost(deliberation_cost)
    vals = exact_option_values(mdp, gamma, pi, beta, pi_omega, eta)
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
    adv = vals.q_omega - vals.v[:, None] + eta
    grad = -mu_u * beta * (1.0 - beta) * adv
    grad[mdp.terminal] = 0.0
    return grad


# ======================================================================== start distribution, optimal floor
def start_distribution(env: Any) -> np.ndarray:
    """``d0`` of a tabular env (``P``, ``terminal``, ``start``): one-hot on ``start``, or uniform over
    the non-terminal states when ``start`` is None."""
    u = getattr(env, "unwrapped", env)
    n = u.P.shape[0]
    start = getattr(u, "start", None)
    d0 = np.zeros(n)
    if start is None:
        d0[~np.asarray(u.terminal, bool)] = 1.0
        return d0 / d0.sum()
    d0[int(start)] = 1.0
    return d0


def mean_floor(env: Any) -> float:
    """The optimal floor: mean over the env's start distribution (uniform over the non-goal cells when
    ``start`` is None) of the optimal expected steps to the goal, by value iteration
    (:func:`options.models.min_expected_steps`: ``T(s) = 1 + min_a Σ_s′ P(s′|s, a) T(s′)``, ``T(goal) = 0``)."""
    u = getattr(env, "unwrapped", env)
    return float(start_distribution(u) @ min_expected_steps(TabularMDP.from_env(u)))
