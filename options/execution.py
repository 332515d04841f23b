"""Call-and-return execution of options in a gymnasium environment: the one place an option runs.

``run_option(env, obs, option, gamma, rng)`` checks ``obs ∈ I_o``, resets the
option, then repeats: ``a = π_o(s)``; step the env; stop when the episode
terminates or is truncated, when the option's time limit is spent, when the
caller's step budget ``max_steps`` is spent, or with probability ``β_o(s')``
(drawn from ``rng``).  It returns the SMDP transition

    reward = Σ_{i<k} γ^i r_i,   discount = γ^k  (0 if the episode terminated)

and the primitive trace — one ``Transition.step`` per primitive action —
that intra-option learners consume.  If ``π_o`` returns another option, that
option is run to its own termination (options call options) and its steps
join the caller's trace and duration.

Budgets and truncation belong here and nowhere else: a transition that spends
``max_steps`` (the episode's step budget) is ``truncated`` — also when the option
would have ended on that step anyway (its time limit, ``β_o``) — as is one whose
world truncated.  The end of an option's own ``time_limit`` is an ordinary
option termination, not a truncation.

An option that would run past ``max_option_steps`` primitive steps in one
execution (default :data:`DEFAULT_MAX_OPTION_STEPS`) raises
:class:`RunawayOptionError` naming it, instead of running forever while its
trace grows; ``max_option_steps=None`` removes the cap where a long option is meant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any
from collections.abc import Callable

import numpy as np

from .option import Option

from .core.checks import check_count, check_gamma
from .core.transition import Transition

__all__ = ["OptionResult", "RunawayOptionError", "run_option", "DEFAULT_MAX_OPTION_STEPS"]

DEFAULT_MAX_OPTION_STEPS = 10_000
"""The default safety cap on one execution of an option, in primitive steps."""


class RunawayOptionError(RuntimeError):
    """An option ran past its safety cap of primitive steps without terminating."""


@dataclass
class OptionResult:
    """What one execution produced."""

    transition: Transition
    trace: list[Transition] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False
    primitive_return: float = 0.0
    """``Σ r_i``, the undiscounted sum of the option's rewards."""

    @property
    def next_obs(self) -> Any:
        return self.transition.next_obs

    @property
    def done(self) -> bool:
        return self.transition.done


def run_option(env, obs: Any, option: Option, gamma: float, rng: np.random.Generator,
               action: Any = None, interrupt: Callable[[Any], bool] | None = None,
               max_steps: int | None = None, max_option_steps: int | None = DEFAULT_MAX_OPTION_STEPS,
               _depth: int = 0) -> OptionResult:
    """Execute ``option`` from ``obs`` until it terminates; see the module docstring.

    Args:
        env (gymnasium.Env): a gymnasium env positioned at ``obs``.
        action: the label stored as the SMDP transition's action (default: the option).
        interrupt: ``obs -> bool`` checked whenever the option would continue;
            ``True`` stops it there (execution with interruption).
        max_steps: the caller's step budget: stop after this many primitive steps even if the
            option would continue; the transition is then ``truncated``.
        max_option_steps: the safety cap (module docstring); ``None`` for none.

    Raises:
        InitiationError: ``obs ∉ I_o``.
        RunawayOptionError: the option would run past ``max_option_steps``.
    """
    max_steps = check_count(max_steps, f"option {option.name!r}: max_steps")
    max_option_steps = check_count(max_option_steps, f"option {option.name!r}: max_option_steps")
    if type(gamma) is not float or not 0.0 < gamma <= 1.0:
        gamma = check_gamma(gamma)
    if _depth > 64:
        raise RecursionError(f"option {option.name!r}: options calling options nested deeper than 64")
    option.check_initiation(obs)
    option.reset(obs)
    start = obs
    rewards: list[float] = []
    trace: list[Transition] = []
    terminated = truncated = interrupted = False
    info: dict[str, Any] = {}
    limit = option.time_limit
    while True:
        choice = option.policy(obs)
        if isinstance(choice, Option):
            budget = None if max_steps is None else max_steps - len(rewards)
            cap = None if max_option_steps is None else max_option_steps - len(rewards)
            sub = run_option(env, obs, choice, gamma, rng, interrupt=None, max_steps=budget,
                             max_option_steps=cap, _depth=_depth + 1)
            trace.extend(sub.trace)
            rewards.extend(t.reward for t in sub.trace)
            next_obs, info = sub.next_obs, sub.info
            terminated, truncated = sub.transition.terminated, sub.transition.truncated
        else:
            next_obs, r, terminated, truncated, info = env.step(choice)
            rewards.append(float(r))
            trace.append(Transition.step(obs, choice, r, next_obs, gamma, terminated, truncated))
        obs = next_obs
        if terminated or truncated:
            break
        if max_steps is not None and len(rewards) >= max_steps:
            truncated = True     # the episode's budget is spent: cut here, also where the option would end now
            break
        if limit is not None and len(rewards) >= limit:
            break
        beta = option.termination(obs)
        if beta >= 1.0 or (beta > 0.0 and rng.random() < beta):
            break
        if interrupt is not None and interrupt(obs):
            interrupted = True
            break
        if max_option_steps is not None and len(rewards) >= max_option_steps:
            raise RunawayOptionError(
                f"option {option.name!r} ran {len(rewards)} primitive steps without terminating, the safety cap "
                f"max_option_steps={max_option_steps}; give it a termination or a time_limit, or raise the cap "
                "(None removes it)")
    transition = Transition.from_rewards(start, option if action is None else action, rewards, obs,
                                         gamma, terminated, truncated)
    return OptionResult(transition, trace, info, interrupted, float(sum(rewards)))
