"""The one SMDP decision loop, and the base of every learner whose actions are options.

A high-level learner learns on an :class:`~options.env.OptionsEnv`: one ``step``
runs one option by call-and-return and leaves the exact SMDP transition in
``env.transition`` (and the option's primitive steps in ``env.trace``).  The loop
of one episode is, for every learner alike::

    s, mask = env.reset(seed=learner's reset seed)
    o = learner.choose(s, mask)                       # behaviour policy over O(s)
    repeat:
        env.execute(o, budget)  →  t = (s, o, Σ_{i<k} γ^i r_i, s', γ^k, terminated, truncated, k)
        o = learner.observe(t, mask(s'), done, trace) # learn; the next option, or None when done
    until done

:func:`run_decisions` is that loop; :class:`OptionLearner` builds ``learn`` on it
(the :mod:`options.core.protocol` verbs) and :func:`evaluate` runs it without learning.
Learners differ only in ``choose`` and ``observe`` — Q-learning updates then chooses,
SARSA chooses then updates, REINFORCE keeps the episode and updates at its end,
intra-option Q-learning updates every option consistent with each step of ``trace``.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .env import OptionsEnv
from .core.checks import check_count
from .core.protocol import Budget, Callback, Learner, episode_stats
from .core.transition import Transition

__all__ = ["OptionLearner", "run_decisions", "evaluate", "check_options_env"]


def check_options_env(env: Any, n_options: int, who: str) -> OptionsEnv:
    """``env`` if it is an :class:`OptionsEnv` over ``n_options`` options, else a ``TypeError``/``ValueError``."""
    if not isinstance(env, OptionsEnv):
        raise TypeError(f"{who} learns on an options.env.OptionsEnv (its actions are options), "
                        f"got a {type(env).__name__}; wrap the world: OptionsEnv(world, options, gamma)")
    if len(env.options) != n_options:
        raise ValueError(f"{who} was built for {n_options} options, the env has {len(env.options)}")
    return env


def run_decisions(env: OptionsEnv, choose: Callable[[Any, np.ndarray], int],
                  observe: Callable[[Transition, np.ndarray, bool, list[Transition]], int | None] | None = None,
                  seed: int | None = None, max_steps: int | None = None) -> dict[str, Any]:
    """One episode of call-and-return decisions on ``env`` (module docstring); returns its statistics.

    ``choose(obs, mask)`` picks the first option; ``observe(t, next_mask, done, trace)``
    sees every SMDP transition and returns the next option (ignored when ``done``).
    Without ``observe`` the next option is ``choose(next_obs, next_mask)``.
    ``max_steps`` cuts the episode (``truncated``) after that many primitive steps.
    """
    obs, info = env.reset(seed=seed)
    mask = info["action_mask"]
    o = choose(obs, mask)
    ret, disc = 0.0, 1.0
    while True:
        budget = None if max_steps is None else max_steps - env.steps
        info = env.execute(o, max_steps=budget)[4]
        t = env.transition          # the one channel; truncated where the budget ran out (run_option decides)
        ret += disc * t.reward
        disc *= t.discount
        done = t.done
        next_mask = info["action_mask"]
        if observe is not None:
            o = observe(t, next_mask, done, env.trace)
        elif not done:
            o = choose(t.next_obs, next_mask)
        if done:
            break
    success = t.terminated and bool(info.get("is_success", True))     # a world may end an episode in failure
    return episode_stats(env.steps, env.decisions, ret, success, t.truncated and not t.terminated)


def evaluate(learner: Learner, env: OptionsEnv, n_episodes: int, deterministic: bool = True,
             seed: int | None = None) -> list[dict[str, Any]]:
    """Run ``learner.predict`` for ``n_episodes`` on ``env`` without learning; per-episode statistics.

    ``seed`` seeds the first reset only (later resets continue the world's generator).
    """
    n_episodes = check_count(n_episodes, "n_episodes", optional=False)

    def choose(obs: Any, mask: np.ndarray) -> int:
        return int(learner.predict(obs, deterministic=deterministic, action_masks=mask)[0])

    return [run_decisions(env, choose, seed=seed if ep == 0 else None) for ep in range(n_episodes)]


class OptionLearner(Learner):
    """A learner over options: ``learn`` runs :func:`run_decisions` with the learner's ``choose``/``observe``.

    Subclasses implement :meth:`act` (the behaviour policy), :meth:`observe` and
    :attr:`n_options`; they may override :meth:`begin_episode`.
    """

    @property
    @abstractmethod
    def n_options(self) -> int:
        """Number of options (actions of the env) the learner chooses among."""

    @abstractmethod
    def act(self, obs: Any, mask: np.ndarray | None = None) -> int:
        """The behaviour policy: an option for ``obs`` among those allowed by ``mask``."""

    @abstractmethod
    def observe(self, t: Transition, next_mask: np.ndarray, done: bool, trace: Sequence[Transition]) -> int | None:
        """Learn from one SMDP transition; return the next option (``None`` when ``done``)."""

    observation_shape: tuple[int, ...] | None = None
    """Shape of one observation of the env the learner last learned on (``None`` before its first ``learn``)."""

    def learned_observation_ndim(self) -> int | None:
        """Axes of :attr:`observation_shape`; ``None`` before the first ``learn`` (for learners on feature maps,
        which cannot tell an observation's shape themselves)."""
        return None if self.observation_shape is None else len(self.observation_shape)

    def begin_episode(self) -> None:
        """Called before every episode of :meth:`learn`."""

    def check_env(self, env: OptionsEnv) -> None:
        """Raise if ``env`` does not fit the learner (beyond its number of options); called by :meth:`learn`."""

    def learn(self, env: OptionsEnv, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> OptionLearner:
        """Learn on ``env`` until the budget is spent or ``callback`` returns ``False`` (:mod:`options.core.protocol`)."""
        env = check_options_env(env, self.n_options, type(self).__name__)
        self.check_env(env)
        budget = Budget(total_steps, total_episodes)
        self.observation_shape = env.observation_space.shape

        def episode() -> dict[str, Any]:
            self.begin_episode()
            return run_decisions(env, self.act, self.observe, seed=self.next_reset_seed(), max_steps=budget.steps_left)

        self._learn_episodes(budget, episode, callback, progress_bar)
        return self
