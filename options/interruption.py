"""Execution of options with interruption (Sutton, Precup & Singh 1999, §6).

Call-and-return commits to an option until ``β_o`` stops it.  With
interruption the agent re-evaluates after every primitive step at which the
running option ``o`` would continue, and stops it as soon as another option
looks better:

    interrupt in s  ⇔  max_{o' ∈ O(s)} Q(s, o') > Q(s, o) + tol

then picks the greedy option in ``s``.  Where ``Q(s, o) = −∞`` (``s ∉ I_o``, the
layout of :meth:`options.models.OptionModels.q_values`) the option is always
interrupted.  The interruption theorem: if ``μ`` is greedy with respect to the
SMDP-optimal ``Q_O*`` and ``μ'`` is ``μ`` with interruption, then
``V_{μ'}(s) ≥ V_{μ}(s) = V_O*(s)`` in every state — with interruption the agent does
at least as well as the SMDP-optimal policy over the same options, and better
wherever an interruption happens with positive probability and changes the choice.

Built on :func:`options.execution.run_option`'s ``interrupt`` hook; an
:class:`~options.env.OptionsEnv` given ``interruption=rule`` executes every option so,
and :func:`run_episode` runs the greedy policy of a rule through the one decision loop.
:func:`interruption_values` evaluates both executions exactly on a tabular
world by one linear solve over (state, running option) pairs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from worlds.validation import declare, real

from .env import OptionsEnv
from .execution import OptionResult, run_option
from .learners import greedy
from .models import TabularMDP
from .option import Option, TabularOption, initiation_mask
from .smdp import run_decisions

__all__ = ["InterruptionRule", "run_with_interruption", "run_episode", "interruption_values"]

QLike = np.ndarray | Callable[[Any], np.ndarray]


class InterruptionRule:
    """``interrupt(s) ⇔ max_{o' ∈ O(s)} Q(s, o') > Q(s, o) + tol`` for a running option ``o``.

    Args:
        q: ``float[n_states, n_options]`` (integer observations) or ``obs -> float[n_options]``.
        options: the options the columns of ``q`` stand for (their initiation sets give ``O(s)``).
        tol: margin that a better option must exceed (guards against round-off ties).
    """

    @declare(tol=real(ge=0))
    def __init__(self, q: QLike, options: Sequence[Option], tol: float = 1e-12):
        self.q = q
        self.options = list(options)
        self.tol = tol
        if isinstance(q, np.ndarray) and (q.ndim != 2 or q.shape[1] != len(self.options)):
            raise ValueError(f"q has shape {q.shape}, expected (n_states, {len(self.options)})")
        tabular = all(isinstance(o, TabularOption) for o in self.options)
        self._init = np.stack([o.init for o in self.options]).T if tabular else None

    def mask(self, obs: Any) -> np.ndarray:
        """``O(obs)``: which options may start in ``obs``."""
        return self._init[int(obs)] if self._init is not None else initiation_mask(self.options, obs)

    def row(self, obs: Any) -> np.ndarray:
        """``Q(obs, ·)``."""
        return self.q[int(obs)] if isinstance(self.q, np.ndarray) else np.asarray(self.q(obs), float)

    def choose(self, obs: Any) -> int:
        """The greedy available option in ``obs`` (lowest index among ties)."""
        return greedy(self.row(obs), self.mask(obs))

    def should_interrupt(self, obs: Any, running: int) -> bool:
        q = self.row(obs)
        mask = self.mask(obs)
        if not mask.any():
            return False
        return bool(q[mask].max() > q[running] + self.tol)

    def hook(self, running: int) -> Callable[[Any], bool]:
        """The ``interrupt(obs)`` callable for :func:`run_option` while option ``running`` executes."""
        return lambda obs: self.should_interrupt(obs, running)


def run_with_interruption(env, obs: Any, option: int, rule: InterruptionRule, gamma: float,
                          rng: np.random.Generator, max_steps: int | None = None) -> OptionResult:
    """Run option index ``option`` from ``obs``, interrupted by ``rule``; ``result.interrupted`` tells."""
    return run_option(env, obs, rule.options[option], gamma, rng, action=option,
                      interrupt=rule.hook(option), max_steps=max_steps)


def run_episode(env, rule: InterruptionRule, gamma: float, interrupt: bool = True, seed: int | None = None,
                max_steps: int | None = None) -> dict[str, Any]:
    """One episode of greedy option selection by ``rule.q`` on the world ``env``, with or without interruption.

    Runs :func:`options.smdp.run_decisions` on an :class:`~options.env.OptionsEnv` over
    ``rule.options`` (``interruption=rule`` when ``interrupt``); ``seed`` seeds the reset.
    Returns the per-episode statistics of :mod:`options.core.protocol` plus ``interruptions``.
    """
    smdp = OptionsEnv(env, rule.options, gamma, max_steps=max_steps, interruption=rule if interrupt else None)
    stats = run_decisions(smdp, lambda obs, mask: rule.choose(obs), seed=seed)
    return stats | {"interruptions": smdp.interruptions}


def interruption_values(mdp: TabularMDP, options: Sequence[TabularOption], q: np.ndarray, gamma: float,
                        interrupt: bool = True, tol: float = 1e-12) -> np.ndarray:
    """Exact ``V(s)`` of greedy selection by ``q`` with (or without) interruption, in every state.

    The execution is a Markov chain over pairs (state ``s``, option ``c`` about
    to act in ``s``).  With ``g(s)`` the greedy option, ``π_c``, ``β_c`` the
    option's policy and termination, ``x_c(s') = 1`` when ``c`` stops in ``s'``
    (probability ``β_c(s')``) or is interrupted there:

        W(s, c) = Σ_a π_c(a|s) [ R(s, a) + γ Σ_{s'} P(s'|s, a) live(s')
                    ( x̄_c(s') W(s', g(s')) + (1 − x̄_c(s')) W(s', c) ) ]

    with ``x̄_c(s') = β_c(s') + (1 − β_c(s')) · interrupt_c(s')``; ``V(s) = W(s, g(s))``.
    """
    n, n_opt = mdp.n_states, len(options)
    q = np.asarray(q, float)
    if q.shape != (n, n_opt):
        raise ValueError(f"q has shape {q.shape}, expected ({n}, {n_opt})")
    init = np.stack([o.init for o in options]).T
    live = ~mdp.terminal
    g = np.array([greedy(q[s], init[s]) if init[s].any() else 0 for s in range(n)])
    pi = np.stack([o.action_probs(mdp.n_actions) for o in options])        # [c, s, a]
    PP = np.einsum("csa,sat->cst", pi, mdp.P)                              # [c, s, s']
    r = np.einsum("csa,sa->cs", pi, mdp.R)                                 # [c, s]
    beta = np.stack([o.beta if o.time_limit != 1 else np.ones(n) for o in options])  # [c, s']
    if interrupt:
        best = np.where(init, q, -np.inf).max(axis=1)                     # [s']
        cut = (best[None, :] > q.T + tol) & init.any(axis=1)[None, :]
    else:
        cut = np.zeros((n_opt, n), bool)
    stop = np.where(cut, 1.0, beta) * live[None, :]                        # x̄_c(s') live(s')
    cont = (1.0 - np.where(cut, 1.0, beta)) * live[None, :]
    A = np.eye(n_opt * n)
    for c in range(n_opt):
        rows = slice(c * n, (c + 1) * n)
        A[rows, c * n:(c + 1) * n] -= gamma * PP[c] * cont[c][None, :]
        move = gamma * PP[c] * stop[c][None, :]                            # to (s', g(s'))
        A[rows, g * n + np.arange(n)] -= move                             # columns are distinct
    W = np.linalg.solve(A, r.reshape(-1)).reshape(n_opt, n)
    V = W[g, np.arange(n)]
    V[~init.any(axis=1) | mdp.terminal] = 0.0
    return V
