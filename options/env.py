"""OptionsEnv: a world plus options as an SMDP gymnasium environment, so any gymnasium learner is the high level.

Description
-----------
``OptionsEnv(env, options, gamma)`` wraps a gymnasium world.  One step of the
wrapper runs one option to its termination by call-and-return
(:func:`options.execution.run_option`) and returns the SMDP transition.
After every step, :attr:`OptionsEnv.transition` holds that exact
:class:`~options.core.transition.Transition` ``(s, o, Σγ^i r_i, s', γ^k, terminated,
truncated, k)`` in the wrapper's observation space, and :attr:`OptionsEnv.trace` the
primitive steps of the option in the world's observations (what intra-option
learners consume).  These two attributes are the one channel of the transition: the
learners of :mod:`options` read them, and ``info`` holds no copy of their fields (a
learner behind gymnasium wrappers reads ``env.get_wrapper_attr("transition")``).

Action space
------------
``Discrete(len(options))``: the index of the option to run.  :meth:`action_masks`
returns ``bool[n_options]`` — which options may start in the current state (their
initiation sets) — the method ``sb3_contrib.MaskablePPO`` reads.  Choosing an
option outside its initiation set is handled by ``invalid_action``:

=============  ==================================================================
``"ignore"``   (default) nothing happens: same observation, reward ``invalid_penalty``,
               a transition of ``k = 0`` steps, ``info["invalid_option"] = True`` (learners without
               masks, e.g. DQN or plain PPO, learn to avoid it)
``"raise"``    :class:`~options.option.InitiationError` naming the option
=============  ==================================================================

Observation space
-----------------
The world's observation, or ``observation(world_obs)`` for an abstraction or
feature map that has an ``observation_space`` (e.g.
:class:`options.abstraction.RoomAbstraction` → ``Discrete``, or
:class:`options.abstraction.RBFFeatures` → ``Box``).  The options always see the
world's observation.

Rewards
-------
``reward = Σ_{i<k} γ^i r_i`` over the option's ``k`` primitive steps
(``reward="discounted"``, default) or ``Σ r_i`` (``reward="sum"``).  The transition's
``k``, ``Σ γ^i r_i`` and ``discount`` (``γ^k``, 0 if the episode terminated) are in
:attr:`OptionsEnv.transition`; ``info`` carries what is not in it: ``primitive_return``
(``Σ r_i``), ``option`` (its name), ``invalid_option``, ``interrupted``, ``steps``
(primitive steps so far this episode), ``action_mask`` (for the next decision), ``is_success``
and the world's last ``info``.  A learner that discounts each decision by a fixed γ
(stable-baselines3) ignores ``γ^k``; the exact SMDP target reads :attr:`OptionsEnv.transition`.  A rejected option (below)
leaves a transition of ``k = 0`` steps with ``discount = 1`` (no time passed).

Episode end
-----------
terminated: the world terminated inside the option.  truncated: the world was
truncated, or ``max_decisions`` options have run, or ``max_steps`` primitive
steps have passed this episode, or the step budget of :meth:`OptionsEnv.execute`
ran out (the running option is cut there).  An option that runs past
``max_option_steps`` primitive steps raises
:class:`~options.execution.RunawayOptionError` naming it.

Generators
----------
``reset(seed=s)`` seeds the world with ``s`` and the wrapper's own ``np_random``
(which draws the options' stochastic terminations ``β_o``, and the actions of stochastic
option policies that take a generator through ``seed(rng)``, e.g.
:class:`~options.option.TabularOption`) with the seed sequence ``[s, 1]``: the two
streams are independent, never the same stream twice.

Starting state
--------------
The world's: ``reset(seed=, options=)`` passes both to the world's ``reset``
(there ``options`` are the world's reset options, e.g. ``{"start": cell}``).

Arguments
---------
``env`` (a gymnasium env), ``options`` (a sequence of :class:`~options.option.Option`),
``gamma`` (0.99), ``observation`` (``None`` = the world's), ``reward``,
``invalid_action``, ``invalid_penalty`` (0.0), ``max_decisions`` (``None``),
``max_steps`` (``None``), ``max_option_steps`` (the safety cap,
:data:`~options.execution.DEFAULT_MAX_OPTION_STEPS`; ``None`` for none), ``interruption``
(``None`` = call-and-return; else an object with ``hook(option_index) -> (obs -> bool)``,
e.g. :class:`options.interruption.InterruptionRule`: the running option is stopped
wherever its hook says so, counted in :attr:`OptionsEnv.interruptions` and ``info["interrupted"]``).

Version history
---------------
* v2: ``info`` no longer copies the transition's ``k``, ``discount`` and ``discounted_return``
  (read :attr:`OptionsEnv.transition`, the one channel).
* v1: ``transition``/``trace`` attributes, ``execute`` with a step budget, the option-termination
  generator seeded apart from the world's, ``max_option_steps``; ``run_high_level`` removed (the
  learners' own ``learn`` runs on this env).
* v0: initial version.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from worlds.validation import LIMITS, choice, declare, integer, optional, real

from .execution import DEFAULT_MAX_OPTION_STEPS, run_option
from .option import Option, initiation_masks
from .core.checks import check_count
from .core.transition import Transition

__all__ = ["OptionsEnv"]


class OptionsEnv(gym.Env):
    """World + options → SMDP env with action masks (see the module docstring for the full reference)."""

    @declare(gamma=real(gt=0, le=1), reward=choice("discounted", "sum"), invalid_action=choice("ignore", "raise"),
             invalid_penalty=real(), max_decisions=optional(integer(ge=1, le=LIMITS["horizon"])),
             max_steps=optional(integer(ge=1, le=LIMITS["horizon"])),
             max_option_steps=optional(integer(ge=1, le=LIMITS["horizon"])))
    def __init__(self, env: gym.Env, options: Sequence[Option], gamma: float = 0.99,
                 observation: Callable[[Any], Any] | None = None, reward: str = "discounted",
                 invalid_action: str = "ignore", invalid_penalty: float = 0.0,
                 max_decisions: int | None = None, max_steps: int | None = None,
                 max_option_steps: int | None = DEFAULT_MAX_OPTION_STEPS, interruption: Any = None):
        if not options:
            raise ValueError("OptionsEnv needs at least one option")
        for i, o in enumerate(options):
            if not isinstance(o, Option):
                raise TypeError(f"options[{i}] is a {type(o).__name__}, not an options.Option")
        if interruption is not None and not callable(getattr(interruption, "hook", None)):
            raise TypeError("interruption must have hook(option_index) -> (obs -> bool), e.g. an InterruptionRule")
        if observation is not None and not hasattr(observation, "observation_space"):
            raise TypeError("observation must have an observation_space (an abstraction or feature map)")
        self.env = env
        self.options = list(options)
        self.gamma = float(gamma)
        self.observation = observation
        self.reward_type = reward
        self.invalid_action = invalid_action
        self.invalid_penalty = float(invalid_penalty)
        self.max_decisions = max_decisions
        self.max_steps = max_steps
        self.max_option_steps = max_option_steps
        self.interruption = interruption
        self.action_space = spaces.Discrete(len(self.options))
        self.observation_space = env.observation_space if observation is None else observation.observation_space
        self.render_mode = getattr(env, "render_mode", None)
        self.metadata = dict(getattr(env, "metadata", {}))
        self._mask_of = initiation_masks(self.options)
        self.world_obs: Any = None
        self._obs: Any = None
        self.transition: Transition | None = None
        self.trace: list[Transition] = []
        self._decisions = 0
        self._steps = 0
        self._interruptions = 0

    @property
    def interruptions(self) -> int:
        """Options stopped by the interruption rule so far this episode."""
        return self._interruptions

    @property
    def steps(self) -> int:
        """Primitive steps so far this episode."""
        return self._steps

    @property
    def decisions(self) -> int:
        """Options chosen so far this episode."""
        return self._decisions

    @property
    def option_names(self) -> list[str]:
        return [o.name for o in self.options]

    def _observe(self, world_obs: Any) -> Any:
        if self.observation is not None:
            return self.observation(world_obs)
        return world_obs.copy() if isinstance(world_obs, np.ndarray) else world_obs

    def action_masks(self) -> np.ndarray:
        """``bool[n_options]``: options whose initiation set holds the current world state."""
        if self.world_obs is None:
            raise RuntimeError("call reset() before action_masks()")
        return self._mask_of(self.world_obs).copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.np_random = np.random.default_rng([int(seed), 1])
            for o in self.options:
                if callable(getattr(o, "seed", None)):
                    o.seed(self.np_random)
        self.world_obs, info = self.env.reset(seed=seed, options=options)
        self._decisions = self._steps = self._interruptions = 0
        self.transition, self.trace = None, []
        info = dict(info)
        info["action_mask"] = self.action_masks()
        self._obs = self._observe(self.world_obs)
        return self._obs, info

    def step(self, action):
        """Run option ``action`` to its termination; see the module docstring."""
        return self.execute(action)

    def execute(self, action, max_steps: int | None = None):
        """:meth:`step` with a step budget: the option is cut (``truncated``) after ``max_steps`` primitive steps."""
        if self.world_obs is None:
            raise RuntimeError("call reset() before step()")
        try:
            a = operator.index(action)
        except TypeError:
            a = -1
        if not 0 <= a < len(self.options):
            raise ValueError(f"action {action!r} is not an option index in [0, {len(self.options)})")
        max_steps = check_count(max_steps, "max_steps")
        option = self.options[a]
        self._decisions += 1
        cut = self.max_decisions is not None and self._decisions >= self.max_decisions
        obs = self._obs
        if not option.initiation(self.world_obs):
            if self.invalid_action == "raise":
                option.check_initiation(self.world_obs)
            self._obs = self._observe(self.world_obs)                  # new data on every call
            self.transition = Transition(obs, a, self.invalid_penalty, self._obs, 1.0, False, cut, 0)
            self.trace = []
            info = {"primitive_return": 0.0, "option": option.name, "invalid_option": True, "steps": self._steps,
                    "action_mask": self.action_masks()}
            return self._obs, self.invalid_penalty, False, cut, info
        budget = max_steps
        if self.max_steps is not None:
            left = self.max_steps - self._steps
            budget = left if budget is None else min(budget, left)
        hook = None if self.interruption is None else self.interruption.hook(a)
        res = run_option(self.env, self.world_obs, option, self.gamma, self.np_random, action=a, interrupt=hook,
                         max_steps=budget, max_option_steps=self.max_option_steps)
        self._interruptions += int(res.interrupted)
        t = res.transition
        self.world_obs = t.next_obs
        self._steps += t.k
        primitive = res.primitive_return
        terminated = t.terminated
        truncated = t.truncated or (not terminated and (cut or (self.max_steps is not None
                                                                 and self._steps >= self.max_steps)))
        next_obs = self._obs = self._observe(self.world_obs)
        if self.observation is None and truncated == t.truncated:
            self.transition = t                                   # already the transition, in the world's terms
        else:
            self.transition = Transition(obs, a, t.reward, next_obs, t.discount, terminated, truncated, t.k)
        self.trace = res.trace
        info = {"primitive_return": primitive, "option": option.name, "invalid_option": False, "interrupted": res.interrupted,
                "steps": self._steps, "world_info": res.info,
                "is_success": bool(res.info.get("is_success", terminated))}
        info["action_mask"] = self.action_masks() if not terminated else np.zeros(len(self.options), bool)
        reward = t.reward if self.reward_type == "discounted" else primitive
        return next_obs, float(reward), bool(terminated), bool(truncated), info

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()
