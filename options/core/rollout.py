"""The one primitive-level loop: every learner over primitive actions steps its world here.

:class:`PrimitiveLoop` owns what stable-baselines3's ``OnPolicyAlgorithm.collect_rollouts``
owns — stepping the world, the budget, truncation, callbacks, per-episode statistics
and the progress bar — and a learner writes only what it does with a step, an episode
or a rollout of ``n`` steps::

    with PrimitiveLoop(learner, env, gamma, budget, act, on_step=..., on_episode=...,
                       callback=callback, progress_bar=progress_bar) as loop:
        while not loop.finished:
            loop.run(max_steps=n)        # None: until the budget is spent or the callback stops
            ...                          # a rollout learner updates here

One step, for every learner alike::

    if no episode is open:  obs = env.reset(seed=learner.next_reset_seed())
    action, extra = act(obs)
    obs', r, terminated, truncated = env.step(to_env(action))
    t = Transition.step(obs, action, r, obs', γ, terminated, truncated or cut)
    on_step(t, extra)
    if t.done:  budget.advance(bar, steps);  on_episode(transitions, stats);  learner.record_episode(stats, callback)

The three shapes of learner:

* per step (one-step actor-critic, DDPG): ``on_step`` learns after every step, and one
  :meth:`PrimitiveLoop.run` spends the whole budget;
* per episode (REINFORCE, natural gradients): ``on_episode`` gets the episode's
  transitions and statistics when it ends, before the callback sees them;
* per rollout (PPO): ``on_step`` stores the step and each ``run(max_steps=n)`` returns
  after at most ``n`` steps; the episode left open goes on in the next ``run``.

Truncation is decided here and only here: a step ``cut`` by the step budget (the
world's episode would go on, but ``total_steps`` are spent with it) is ``truncated``;
its ``discount`` stays ``γ``, as the next state is not terminal.  The step budget is
exact: ``learn(total_steps=n)`` spends ``n`` steps, so ``learner.num_timesteps`` grows by
``n`` (unless ``total_episodes`` or the callback ends it first).  The budget counts
steps at episode ends, so it is spent only there, and the callback stops only there.

Per-episode statistics (:func:`options.core.protocol.episode_stats`): ``steps`` =
``decisions``, ``return`` = ``Σ_t γ^t r_t``, ``success`` = terminated, ``truncated`` (cut by
the world's time limit or the budget, and not terminated), and ``reward_sum`` = ``Σ_t r_t``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .protocol import Budget, Callback, Learner, episode_stats
from .transition import Transition

__all__ = ["PrimitiveLoop", "Act", "OnStep", "OnEpisode"]

Act = Callable[[Any], tuple[Any, Any]]
"""``act(obs) -> (action, extra)``: the action the transition records, and what the learner wants back with the
step in ``on_step`` (a sampled tensor, say; ``None`` where it wants nothing)."""

OnStep = Callable[[Transition, Any], None]
"""``on_step(t, extra)``: called after every step, before the episode (if ``t`` ends it) is finished."""

OnEpisode = Callable[[list[Transition], dict[str, Any]], None]
"""``on_episode(transitions, stats)``: called when an episode ends, after the budget counted it and before the
callback sees its statistics."""


class PrimitiveLoop:
    """The loop over primitive steps of one ``learn`` call (see the module docstring).

    ``learner`` gives the reset seeds (:meth:`~options.core.protocol.Learner.next_reset_seed`)
    and records the statistics (:meth:`~options.core.protocol.Learner.record_episode`);
    ``gamma`` discounts the transitions and the returns; ``budget`` is the ``learn`` call's
    :class:`~options.core.protocol.Budget`; ``to_env(action)`` is what the world is sent
    (default: the action itself).  The episode's transitions are kept only for
    ``on_episode``.  Use it as a context manager (or call :meth:`close`) so the progress
    bar closes.
    """

    def __init__(self, learner: Learner, env: Any, gamma: float, budget: Budget, act: Act, *,
                 to_env: Callable[[Any], Any] | None = None, on_step: OnStep | None = None,
                 on_episode: OnEpisode | None = None, callback: Callback | None = None,
                 progress_bar: bool = False):
        self.learner, self.env, self.gamma, self.budget = learner, env, float(gamma), budget
        self.act, self.to_env, self.on_step, self.on_episode = act, to_env, on_step, on_episode
        self.callback = callback
        self.bar = budget.progress_bar(progress_bar, type(learner).__name__)
        self.stopped = False
        """The callback asked to stop (returned ``False``)."""
        self.obs: Any = None
        """The observation the next step starts from; ``None`` when no episode is open."""
        self.transitions: list[Transition] = []
        self._new_episode()

    def _new_episode(self) -> None:
        """Zero the open episode's counts: ``episode_steps`` (its steps so far), its return and reward sum."""
        self.episode_steps, self._ret, self._disc, self._reward_sum = 0, 0.0, 1.0, 0.0

    @property
    def finished(self) -> bool:
        """The budget is spent or the callback stopped: no step is left to take."""
        return self.stopped or self.budget.spent

    @property
    def timesteps(self) -> int:
        """Primitive steps of the learner's life so far, the open episode's included."""
        return self.learner.num_timesteps + self.episode_steps

    def run(self, max_steps: int | None = None) -> int:
        """Take steps until :attr:`finished` or ``max_steps`` steps (``None``: no limit); the number taken."""
        n = 0
        while not self.finished and (max_steps is None or n < max_steps):
            self.step()
            n += 1
        return n

    def step(self) -> Transition:
        """One step (resetting the world first when no episode is open); finishes the episode it ends."""
        if self.obs is None:
            self.obs, _ = self.env.reset(seed=self.learner.next_reset_seed())
        obs = self.obs
        action, extra = self.act(obs)
        nxt, r, terminated, truncated, _ = self.env.step(action if self.to_env is None else self.to_env(action))
        left = self.budget.steps_left
        cut = not (terminated or truncated) and left is not None and self.episode_steps + 1 >= left
        t = Transition.step(obs, action, float(r), nxt, self.gamma, terminated, truncated or cut)
        self.episode_steps += 1
        self._ret += self._disc * t.reward
        self._reward_sum += t.reward
        self._disc *= self.gamma
        if self.on_episode is not None:
            self.transitions.append(t)
        if self.on_step is not None:
            self.on_step(t, extra)
        if t.done:
            self._finish(t)
        else:
            self.obs = nxt
        return t

    def _finish(self, last: Transition) -> None:
        stats = episode_stats(self.episode_steps, self.episode_steps, self._ret, last.terminated,
                              last.truncated and not last.terminated, reward_sum=self._reward_sum)
        episode, self.transitions, self.obs = self.transitions, [], None
        self._new_episode()
        self.budget.advance(self.bar, stats["steps"])
        if self.on_episode is not None:
            self.on_episode(episode, stats)
        self.stopped = self.learner.record_episode(stats, self.callback)

    def close(self) -> None:
        """Close the progress bar."""
        self.bar.close()

    def __enter__(self) -> PrimitiveLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
