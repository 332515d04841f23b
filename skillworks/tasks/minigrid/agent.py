"""A MiniGrid agent through options: the learned navigation skill, the options over it, and SMDP
Q-learning over those options; its training, with every env frame counted, and its held-out evaluation.

Per seed ``s``:

1. the navigation skill learns from ``skill.frames`` frames of the task's env
   (:func:`skillworks.tasks.minigrid.skills.train_navigation`);
2. a high level, :class:`options.learners.QLearning` (SMDP Q-learning,
   ``Q(s, o) ← Q(s, o) + α [Σ_{i<k} γ^i r_i + γ^k max_{o'∈O(s')} Q(s', o') − Q(s, o)]``), learns over
   :func:`~skillworks.tasks.minigrid.options.minigrid_options` through :class:`options.env.OptionsEnv`
   on :class:`~skillworks.tasks.minigrid.options.HighLevelState`, in chunks of ``check_every`` frames;
   after each chunk its greedy policy is checked on ``check_episodes`` validation layouts, and
   :attr:`AgentResult.frames_to_goal` is the frames spent (skill and high level) when that check first
   reaches ``goal``.

Layouts: the env is reset with a seed drawn from ``s`` once per phase and then continues its own
generator, so training sees a fresh layout every episode and no list of seeds.  Training reset seeds are
below :data:`VALIDATION_SEEDS`; validation uses ``VALIDATION_SEEDS + i`` and the held-out evaluation
``HELD_OUT_SEEDS + i``: the three sets are disjoint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from worlds.validation import declare_fields

from options.core.checks import check_count
from options.env import OptionsEnv
from options.learners import QLearning
from options.smdp import run_decisions

from .options import HighLevelState, minigrid_options
from .skills import NavigationConfig, NavigationSkill, train_navigation
from .world import make_world, task

__all__ = ["AgentConfig", "AgentResult", "MiniGridAgent", "options_env", "train_agent", "HELD_OUT_SEEDS", "VALIDATION_SEEDS"]

HELD_OUT_SEEDS = 2_000_000_000
"""First reset seed of the held-out evaluation."""
VALIDATION_SEEDS = 1_000_000_000
"""First reset seed of the validation checks; every training reset seed lies below it."""


@declare_fields()
@dataclass
class AgentConfig:
    """Settings of :func:`train_agent`.

    Attributes:
        task: a key of :data:`skillworks.tasks.minigrid.world.TASKS`.
        skill: the navigation skill's settings and frames.
        high_frames: most env frames of the high level's learning.
        alpha, epsilon, gamma: SMDP Q-learning's step size, exploration rate and discount.
        check_every: frames between validation checks.
        check_episodes: validation episodes per check.
        goal: the success rate a check must reach to stop learning.
    """

    task: str = "doorkey_8x8"
    skill: NavigationConfig = field(default_factory=NavigationConfig)
    high_frames: int = 40_000
    alpha: float = 0.5
    epsilon: float = 0.1
    gamma: float = 0.99
    check_every: int = 5_000
    check_episodes: int = 50
    goal: float = 0.9

    def __post_init__(self):
        task(self.task)
        for name in ("high_frames", "check_every", "check_episodes"):
            check_count(getattr(self, name), name, optional=False)
        if not 0.0 <= self.goal <= 1.0:
            raise ValueError(f"goal must lie in [0, 1], got {self.goal}")


def options_env(key: str, skill: NavigationSkill, gamma: float = 0.99, discrete: bool = True) -> OptionsEnv:
    """``OptionsEnv(world, minigrid_options(world, …), gamma, observation=HighLevelState(world, …))`` over a
    new world of task ``key`` (``discrete=False``: the high level's one-hot ``Box`` view, for neural learners)."""
    spec = task(key)
    world = make_world(key)
    return OptionsEnv(world, minigrid_options(world, spec, skill), gamma=gamma,
                      observation=HighLevelState(world, spec, discrete))


class MiniGridAgent:
    """A trained skill and high level; :meth:`env` builds an :class:`OptionsEnv` over a fresh world for them."""

    def __init__(self, config: AgentConfig, skill: NavigationSkill, learner: QLearning):
        self.config, self.skill, self.learner = config, skill, learner
        self.spec = task(config.task)

    def env(self) -> OptionsEnv:
        """A new world of the task with this agent's options and high-level observation."""
        return options_env(self.config.task, self.skill, self.config.gamma)

    def success_rate(self, n_episodes: int, first_seed: int = HELD_OUT_SEEDS, env: OptionsEnv | None = None) -> float:
        """Fraction of ``n_episodes`` greedy episodes, reset seeds ``first_seed + i``, that reach the goal
        (the world's ``is_success``: terminated with reward > 0)."""
        env = env if env is not None else self.env()

        def choose(obs, mask):
            return int(self.learner.predict(obs, deterministic=True, action_masks=mask)[0])

        wins = [run_decisions(env, choose, seed=first_seed + i)["success"] for i in range(n_episodes)]
        return float(np.mean(wins))


@dataclass
class AgentResult:
    """What :func:`train_agent` returns.

    Attributes:
        agent: the trained agent.
        skill_frames, high_frames: env frames spent by each phase.
        frames_to_goal: total frames when a validation check first reached the goal (``None``: never).
        checks: ``(total frames, validation success)`` after each chunk.
    """

    agent: MiniGridAgent
    skill_frames: int
    high_frames: int
    frames_to_goal: int | None
    checks: list[tuple[int, float]]

    @property
    def frames(self) -> int:
        """All env frames spent learning."""
        return self.skill_frames + self.high_frames


def train_agent(config: AgentConfig, seed: int, progress: bool = False) -> AgentResult:
    """Train the skill, then the high level until a check reaches ``goal`` or ``high_frames`` are spent
    (module docstring); one ``seed`` fixes every generator, so a seed gives the same numbers in a new process."""
    spec = task(config.task)
    skill_seed, high_seed = (int(v) % VALIDATION_SEEDS for v in np.random.SeedSequence(seed).generate_state(2))
    skill = train_navigation(make_world(config.task), config.skill, skill_seed, spec.openings, progress)
    env = options_env(config.task, skill, config.gamma)
    learner = QLearning(env.observation_space.n, env.action_space.n, alpha=config.alpha, epsilon=config.epsilon,
                        seed=high_seed)
    agent = MiniGridAgent(config, skill, learner)
    check_env = agent.env()
    checks: list[tuple[int, float]] = []
    frames_to_goal = None
    bar = tqdm(total=config.high_frames, desc=f"{config.task} high level, seed {seed}", disable=not progress,
               leave=False)
    while learner.num_timesteps < config.high_frames:
        before = learner.num_timesteps
        learner.learn(env, total_steps=min(config.check_every, config.high_frames - before))
        bar.update(learner.num_timesteps - before)
        rate = agent.success_rate(config.check_episodes, VALIDATION_SEEDS, check_env)
        checks.append((skill.frames + learner.num_timesteps, rate))
        if rate >= config.goal:
            frames_to_goal = skill.frames + learner.num_timesteps
            break
    bar.close()
    return AgentResult(agent, skill.frames, learner.num_timesteps, frames_to_goal, checks)
