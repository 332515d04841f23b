"""The one primitive-level loop (options.core.rollout.PrimitiveLoop) against hand computation on a counting world:
where the step budget cuts an episode, the discount of the cut step, the per-episode statistics, the reset
seeds, the callback's stop, the order of the hooks, a rollout that leaves its episode open, and the exact step
budget of every learner over primitive actions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from options.core.protocol import Budget, Learner
from options.core.rollout import PrimitiveLoop
from skills.ddpg import DDPG
from skills.gradients import PPO, ActorCritic, Reinforce
from skills.natural import EpisodicNAC, NaturalPolicyGradient
from skills.policies import MLPPolicy

GAMMA = 0.9


class Counter(gym.Env):
    """Observation ``[t]``, reward ``t + 1`` at step ``t``; terminates after ``end`` steps, or is truncated after
    ``limit`` (the world's own time limit).  Remembers every reset seed."""

    def __init__(self, end: int = 5, limit: int | None = None, box: bool = False):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32) if box else gym.spaces.Discrete(2)
        self.end, self.limit, self.t, self.seeds = end, limit, 0, []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.seeds.append(seed)
        self.t = 0
        return np.array([0.0]), {}

    def step(self, action):
        r = float(self.t + 1)
        self.t += 1
        truncated = self.limit is not None and self.t >= self.limit
        return np.array([float(self.t)]), r, self.t >= self.end, truncated, {}


class _Probe(Learner):
    """Just the protocol's counters and statistics (the leading ``_`` keeps it out of the registry)."""

    def __init__(self, seed: int | None = 3):
        self._init_protocol(seed)

    def learn(self, env, total_steps=None, total_episodes=None, callback=None, progress_bar=False):
        raise NotImplementedError

    def _predict(self, observation, state, deterministic, mask):
        return 0, None

    def _get_state(self):
        return {}, {}

    @classmethod
    def _from_state(cls, config, arrays, **code):
        return cls()


def act(obs):
    return 1, float(obs[0])                                   # the extra comes back with the step


def discounted(rewards) -> float:
    return sum(GAMMA ** k * r for k, r in enumerate(rewards))


def test_the_step_budget_cuts_the_last_episode_and_the_cut_step_still_bootstraps():
    env, learner, steps, episodes = Counter(end=5), _Probe(), [], []
    with PrimitiveLoop(learner, env, GAMMA, Budget(total_steps=7), act,
                       on_step=lambda t, extra: steps.append((t, extra)),
                       on_episode=lambda ts, stats: episodes.append(ts)) as loop:
        assert loop.run() == 7
        assert loop.finished and not loop.stopped
    assert [extra for _, extra in steps] == [0, 1, 2, 3, 4, 0, 1]
    first_end, cut = steps[4][0], steps[6][0]
    assert first_end.terminated and not first_end.truncated and first_end.discount == 0.0
    assert cut.truncated and not cut.terminated and cut.discount == GAMMA
    assert cut.reward == 2.0 and np.array_equal(cut.next_obs, [2.0])
    assert all(t.discount == GAMMA and not t.done for t, _ in steps[:4] + steps[5:6])
    assert [len(ts) for ts in episodes] == [5, 2] and episodes[1][-1] is cut
    assert learner.episode_stats == [
        {"steps": 5, "decisions": 5, "return": pytest.approx(discounted([1, 2, 3, 4, 5])), "success": True,
         "truncated": False, "reward_sum": 15.0},
        {"steps": 2, "decisions": 2, "return": pytest.approx(1 + GAMMA * 2), "success": False,
         "truncated": True, "reward_sum": 3.0}]
    assert (learner.num_timesteps, learner.num_episodes) == (7, 2)
    assert env.seeds == [3, None]                             # the learner's seed on its first episode only


def test_the_worlds_time_limit_is_a_truncation_and_a_budget_that_fits_cuts_nothing():
    env, learner = Counter(end=10, limit=4), _Probe(seed=None)
    with PrimitiveLoop(learner, env, GAMMA, Budget(total_steps=8), act) as loop:
        loop.run()
    assert [(s["steps"], s["success"], s["truncated"]) for s in learner.episode_stats] == [(4, False, True)] * 2
    env, learner = Counter(end=4), _Probe()
    with PrimitiveLoop(learner, env, GAMMA, Budget(total_steps=8), act) as loop:
        loop.run()
    assert [(s["steps"], s["success"], s["truncated"]) for s in learner.episode_stats] == [(4, True, False)] * 2


def test_a_callback_returning_false_stops_at_the_end_of_that_episode_after_the_episode_hook():
    events, seen = [], []

    def callback(stats):
        events.append("callback")
        seen.append(stats["steps"])
        return None if len(seen) == 1 else False              # None goes on; only False stops

    learner = _Probe()
    with PrimitiveLoop(learner, Counter(end=3), GAMMA, Budget(total_episodes=10), act,
                       on_step=lambda t, _: events.append("step"),
                       on_episode=lambda ts, stats: events.append("episode"), callback=callback) as loop:
        assert loop.run() == 6
        assert loop.stopped and loop.finished
        assert loop.run() == 0
    assert events == ["step"] * 3 + ["episode", "callback"] + ["step"] * 3 + ["episode", "callback"]
    assert (learner.num_episodes, learner.num_timesteps) == (2, 6)


def test_a_rollout_leaves_its_episode_open_and_the_next_rollout_continues_it():
    env, learner, rows = Counter(end=5), _Probe(), []
    with PrimitiveLoop(learner, env, GAMMA, Budget(total_steps=12), act,
                       on_step=lambda t, extra: rows.append(extra)) as loop:
        assert loop.run(max_steps=3) == 3
        assert rows == [0, 1, 2] and loop.episode_steps == 3 and loop.timesteps == 3
        assert learner.num_episodes == 0 and env.seeds == [3] and np.array_equal(loop.obs, [3.0])
        assert loop.run(max_steps=3) == 3                     # the open episode ends, the next begins
        assert rows == [0, 1, 2, 3, 4, 0] and env.seeds == [3, None]
        assert learner.episode_stats[0]["steps"] == 5 and loop.timesteps == 6
        while not loop.finished:
            loop.run(max_steps=3)
    assert rows == [0, 1, 2, 3, 4] * 2 + [0, 1]
    assert [(s["steps"], s["truncated"]) for s in learner.episode_stats] == [(5, False), (5, False), (2, True)]
    assert learner.num_timesteps == 12


def _discrete_learners(env):
    policy = lambda: MLPPolicy(1, 2, hidden=(4,), seed=0)    # noqa: E731
    return [Reinforce(env, policy(), episodes_per_update=2, seed=0), ActorCritic(env, policy(), seed=0),
            PPO(env, policy(), n_steps=4, batch_size=2, n_epochs=1, seed=0),
            NaturalPolicyGradient(env, policy(), episodes_per_update=2, seed=0),
            EpisodicNAC(env, policy(), episodes_per_update=2, seed=0)]


@pytest.mark.parametrize("index", range(6), ids=["Reinforce", "ActorCritic", "PPO", "NaturalPolicyGradient",
                                                 "EpisodicNAC", "DDPG"])
def test_every_primitive_learner_spends_exactly_the_step_budget(index):
    env = Counter(end=5, box=index == 5)
    learner = DDPG(env, seed=0, hidden=(4,), learning_starts=3, batch_size=2) if index == 5 \
        else _discrete_learners(env)[index]
    learner.learn(env, total_steps=13)                        # ends 3 steps into the third episode
    assert learner.num_timesteps == 13 and learner.num_episodes == 3
    assert [(s["steps"], s["success"], s["truncated"]) for s in learner.episode_stats] == [
        (5, True, False), (5, True, False), (3, False, True)]
    g = learner.cfg.gamma
    assert learner.episode_stats[-1]["return"] == pytest.approx(1 + 2 * g + 3 * g ** 2)
    learner.learn(env, total_steps=2)                         # a later call starts a fresh episode
    assert learner.num_timesteps == 15 and learner.episode_stats[-1]["steps"] == 2
    assert env.seeds == [0, None, None, None]
