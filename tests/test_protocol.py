"""The learner protocol, checked for every registered learner (in the manner of stable-baselines3's tests
that loop over all algorithms): learn returns self, predict returns (action, state) in the action space and
respects a mask, save → load predicts and continues learning identically, a callback returning False stops
at once, step budgets are exact, and every learner class is registered here.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from options.core.checkpoint import CheckpointError
from options.critic import TabularOptionCritic, TorchOptionCritic
from options.env import OptionsEnv
from options.gradient import OptionPolicyGradient
from options.room_options import hallway_options
from options.intra import IntraOptionQLearning
from skillworks.tasks.kitchen.rank_posterior import RankPosterior, order_model_env
from skillworks.tasks.pusht.planner import PushPlanner
from options.learners import SARSA, LinearQLearning, QLearning
from options.models import primitive_options
from options.core.protocol import STATS_KEYS, Budget, registered
from options.core.values import MonteCarlo, Tabular
from skills.ddpg import DDPG
from skills.gradients import PPO, ActorCritic, Reinforce
from skills.natural import EpisodicNAC, NaturalPolicyGradient
from skills.policies import MLPPolicy
from worlds.grid import GridWorld
from worlds.kitchen_tasks import make_task
from worlds.layouts import FOUR_ROOMS, START
from worlds.pendulum import PendulumEnv

N = FOUR_ROOMS.n_cells


def hallway_env() -> OptionsEnv:
    """The four rooms with primitives and hallway options (12 options); episodes cut at 300 steps."""
    options = primitive_options(N, 4) + hallway_options(FOUR_ROOMS)
    return OptionsEnv(GridWorld(start=START, slip=1 / 3), options, 0.9, max_steps=300)


def grid() -> GridWorld:
    return GridWorld(start=START, slip=1 / 3, max_episode_steps=300)


def cartpole() -> gym.Env:
    return gym.make("CartPole-v1", max_episode_steps=60)


class OneHot:
    def __call__(self, s):
        x = np.zeros(N)
        x[int(s)] = 1.0
        return x


@dataclass
class Case:
    """How to build one learner on a small task, and the code its ``load`` needs again."""

    make: Callable[[Any], Any]
    env: Callable[[], Any]
    code: Callable[[], dict] = dict
    mask_size: int = 4
    twin: Callable[[Any], Any] = copy.deepcopy
    """An env in the same state as the given one (to continue learning alike after a load)."""


CASES: dict[str, Case] = {
    "options.learners.QLearning": Case(lambda env: QLearning(N, 12, seed=1), hallway_env, mask_size=12),
    "options.learners.SARSA": Case(lambda env: SARSA(N, 12, seed=1), hallway_env, mask_size=12),
    "options.learners.LinearQLearning": Case(lambda env: LinearQLearning(OneHot(), N, 12, seed=1), hallway_env,
                                             lambda: {"features": OneHot()}, mask_size=12),
    "options.gradient.OptionPolicyGradient": Case(
        lambda env: OptionPolicyGradient(12, n_states=N, baseline=MonteCarlo(Tabular(N)), seed=1), hallway_env,
        mask_size=12),
    "options.intra.IntraOptionQLearning": Case(lambda env: IntraOptionQLearning(env.options, 4, seed=1), hallway_env,
                                               lambda: {"options": hallway_env().options}, mask_size=12),
    "options.critic.tabular.TabularOptionCritic": Case(lambda env: TabularOptionCritic(env, seed=1, max_steps=300),
                                                       grid, lambda: {"env": grid()}),
    "options.critic.neural.TorchOptionCritic": Case(
        lambda env: TorchOptionCritic(env, hidden=(16,), seed=1, max_steps=60), cartpole,
        lambda: {"env": cartpole()}, mask_size=2),
    "skills.gradients.Reinforce": Case(lambda env: Reinforce(env, MLPPolicy(4, 2, hidden=(16,)), seed=1), cartpole,
                                       lambda: {"env": cartpole()}, mask_size=2),
    "skills.gradients.ActorCritic": Case(lambda env: ActorCritic(env, MLPPolicy(4, 2, hidden=(16,)), seed=1),
                                         cartpole, lambda: {"env": cartpole()}, mask_size=2),
    "skills.natural.NaturalPolicyGradient": Case(
        lambda env: NaturalPolicyGradient(env, MLPPolicy(4, 2, hidden=(16,)), episodes_per_update=2, seed=1),
        cartpole, lambda: {"env": cartpole()}, mask_size=2),
    "skills.natural.EpisodicNAC": Case(
        lambda env: EpisodicNAC(env, MLPPolicy(4, 2, hidden=(16,)), episodes_per_update=2, seed=1), cartpole,
        lambda: {"env": cartpole()}, mask_size=2),
    "skills.ddpg.DDPG": Case(lambda env: DDPG(env, hidden=(16,), learning_starts=20, batch_size=16, buffer_size=500,
                                              seed=1), lambda: PendulumEnv(continuous=True, max_steps=30),
                             mask_size=0),
    "skills.gradients.PPO": Case(lambda env: PPO(env, MLPPolicy(4, 2, hidden=(16,)), n_steps=64, batch_size=32,
                                                 n_epochs=2, seed=1), cartpole, lambda: {"env": cartpole()},
                                 mask_size=2),
}

CASES["skillworks.tasks.kitchen.rank_posterior.RankPosterior"] = Case(lambda env: RankPosterior(3, env.option_names, seed=1),
                                                    lambda: order_model_env(make_task(3, 1, 0)), mask_size=12)


def pusht_env():
    """The push options on PushT, episodes cut at 30 env steps (skipped without the pusht extra)."""
    pytest.importorskip("gym_pusht", reason="PushT needs the pusht extra (gym-pusht)")
    from skillworks.tasks.pusht.options import push_env
    from skillworks.tasks.pusht.world import make_world
    return push_env(world=make_world(max_episode_steps=30))[0]


def pusht_twin(env):
    """A new PushT options env whose generators are in ``env``'s states (pymunk 6's spaces do not deep-copy)."""
    twin = pusht_env()
    twin.reset(seed=0)
    twin.np_random.bit_generator.state = env.np_random.bit_generator.state
    twin.env.unwrapped.np_random.bit_generator.state = env.env.unwrapped.np_random.bit_generator.state
    return twin


CASES["skillworks.tasks.pusht.planner.PushPlanner"] = Case(lambda env: PushPlanner(env, explore=3, seed=1), pusht_env,
                                                           lambda: {"env": pusht_env()}, mask_size=54, twin=pusht_twin)


def test_every_learner_is_registered_and_has_a_conformance_case():
    """Adding a learner without a case here fails: the registry is every concrete Learner subclass
    (of the project's packages: a user's learner defined elsewhere, e.g. in a docs example, registers too)."""
    ours = {name for name in registered() if name.split(".")[0] in ("options", "skills", "skillworks")}
    assert ours == set(CASES)


@pytest.fixture(params=sorted(CASES))
def case(request) -> tuple[str, Case]:
    return request.param, CASES[request.param]


def observations(env, n: int = 6) -> list:
    """A few observations of the env's world (reset with fixed seeds)."""
    return [env.reset(seed=100 + i)[0] for i in range(n)]


def predictions(learner, obs_list, deterministic: bool) -> list:
    return [learner.predict(o, deterministic=deterministic)[0] for o in obs_list]


def test_learn_returns_self_and_records_the_protocol_statistics(case):
    name, c = case
    env = c.env()
    learner = c.make(env)
    assert learner.learn(env, total_episodes=3) is learner
    assert len(learner.episode_stats) == 3 and learner.num_episodes == 3
    for stats in learner.episode_stats:
        assert set(STATS_KEYS) <= set(stats)
        assert stats["steps"] >= 1 and 1 <= stats["decisions"] <= stats["steps"]
        assert isinstance(stats["success"], bool) and isinstance(stats["truncated"], bool)
        assert not (stats["success"] and stats["truncated"])
    assert learner.num_timesteps == sum(s["steps"] for s in learner.episode_stats)
    learner.learn(env, total_episodes=1)                                     # learning continues
    assert len(learner.episode_stats) == 4


def test_predict_returns_action_and_state_in_the_action_space_respecting_a_mask(case):
    name, c = case
    env = c.env()
    learner = c.make(env).learn(env, total_episodes=2)
    if c.mask_size == 0:                          # continuous (Box) actions: in the box, and any mask is refused
        for obs in observations(env, 3):
            for deterministic in (True, False):
                action, state = learner.predict(obs, deterministic=deterministic)
                assert state is None and env.action_space.contains(action)
            with pytest.raises(ValueError, match="mask"):
                learner.predict(obs, action_masks=np.ones(1, bool), deterministic=True)
        return
    for obs in observations(env, 3):
        for deterministic in (True, False):
            out = learner.predict(obs, deterministic=deterministic)
            assert isinstance(out, tuple) and len(out) == 2
            assert env.action_space.contains(int(out[0]))
            for only in (1, c.mask_size - 1):
                mask = np.zeros(c.mask_size, bool)
                mask[only] = True
                assert int(learner.predict(obs, action_masks=mask, deterministic=deterministic)[0]) == only
        with pytest.raises(ValueError):
            learner.predict(obs, action_masks=np.zeros(c.mask_size, bool), deterministic=True)


def own_rollout(learner, env, seed: int) -> tuple[float, int]:
    """Undiscounted return and length of one greedy episode, driven by ``learner.predict`` one observation at a time."""
    obs, _ = env.reset(seed=seed)
    masked = hasattr(env, "action_masks")
    total, length, state, done = 0.0, 0, None, False
    while not done:
        mask = env.action_masks() if masked else None
        action, state = learner.predict(obs, state=state, episode_start=length == 0, deterministic=True,
                                        action_masks=mask)
        obs, r, terminated, truncated, _ = env.step(action)
        total, length, done = total + float(r), length + 1, terminated or truncated
    return total, length


def test_stable_baselines3_evaluate_policy_drives_every_learner(case):
    """SB3's own ``evaluate_policy`` (sb3-contrib's maskable one where the env has action masks) runs the learner
    on a one-env ``DummyVecEnv``, so ``predict`` sees batches of one; its greedy episodes equal the learner's
    own greedy episodes from the same reset seeds."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    name, c = case
    env = c.env()
    learner = c.make(env).learn(env, total_episodes=2)
    masked = hasattr(env, "action_masks")
    if masked:
        from sb3_contrib.common.maskable.evaluation import evaluate_policy
    else:
        from stable_baselines3.common.evaluation import evaluate_policy
    seeds = (11, 12)
    expected = [own_rollout(learner, c.env(), seed) for seed in seeds]
    got = []
    for seed in seeds:
        vec = DummyVecEnv([lambda: Monitor(c.env())])
        vec.seed(seed)
        rewards, lengths = evaluate_policy(learner, vec, n_eval_episodes=1, deterministic=True,
                                           return_episode_rewards=True)
        got.append((float(rewards[0]), int(lengths[0])))
    assert [length for _, length in got] == [length for _, length in expected]
    assert [r for r, _ in got] == pytest.approx([r for r, _ in expected])


def test_a_batch_of_observations_predicts_row_by_row(case):
    name, c = case
    env = c.env()
    learner = c.make(env).learn(env, total_episodes=2)
    probe = observations(c.env(), 4)
    rows = [learner.predict(o, deterministic=True) for o in probe]
    actions, states = learner.predict(np.stack([np.asarray(o) for o in probe]), deterministic=True)
    assert len(actions) == len(probe)
    assert np.allclose(np.asarray(actions, float), np.asarray([a for a, _ in rows], float))
    assert (states is None) == all(s is None for _, s in rows)
    if states is not None:
        assert list(states) == [s for _, s in rows]


def test_save_load_gives_identical_predictions_and_identical_continued_learning(case, tmp_path):
    name, c = case
    env = c.env()
    learner = c.make(env).learn(env, total_episodes=2)
    twin_env = c.twin(env)
    loaded = type(learner).load(learner.save(tmp_path / "learner"), **c.code())
    assert type(loaded) is type(learner)
    assert loaded.episode_stats == learner.episode_stats and loaded.num_timesteps == learner.num_timesteps
    probe = observations(c.env())
    assert predictions(loaded, probe, True) == predictions(learner, probe, True)
    assert predictions(loaded, probe, False) == predictions(learner, probe, False)   # the generators too
    learner.learn(env, total_episodes=2)
    loaded.learn(twin_env, total_episodes=2)
    assert loaded.episode_stats == learner.episode_stats
    assert predictions(loaded, probe, False) == predictions(learner, probe, False)


def test_a_callback_returning_false_stops_at_once_and_only_false_stops(case):
    name, c = case
    env = c.env()
    seen = []
    learner = c.make(env).learn(env, total_episodes=5, callback=lambda stats: seen.append(stats) or len(seen) < 2)
    assert len(seen) == 2 and len(learner.episode_stats) == 2 and seen == learner.episode_stats
    for value in (None, True, 0, ""):
        other = c.make(env).learn(env, total_episodes=2, callback=lambda stats, v=value: v)
        assert len(other.episode_stats) == 2


def test_a_step_budget_is_exact_and_cuts_the_last_episode(case):
    name, c = case
    env = c.env()
    learner = c.make(env).learn(env, total_steps=25)
    assert learner.num_timesteps == 25
    last = learner.episode_stats[-1]
    assert last["truncated"] or last["success"]                  # cut by the budget, unless it ended right there


@pytest.mark.parametrize("kwargs, match", [
    ({}, "total_steps or total_episodes"),
    ({"total_steps": 0}, "total_steps = .*: must be an integer ≥ 1"),
    ({"total_episodes": -5}, "total_episodes = .*: must be an integer ≥ 1"),
    ({"total_episodes": 2.5}, "total_episodes = .*: must be an integer ≥ 1"),
    ({"total_steps": True}, "total_steps = .*: must be an integer ≥ 1"),
])
def test_bad_budgets_are_refused_by_every_learner(case, kwargs, match):
    name, c = case
    env = c.env()
    with pytest.raises(ValueError, match=match):
        c.make(env).learn(env, **kwargs)


def test_budget_stops_at_the_first_limit():
    b = Budget(total_steps=10, total_episodes=3)
    b.add(4)
    assert not b.spent and b.steps_left == 6
    b.add(7)
    assert b.spent


def test_loading_another_learners_checkpoint_is_a_checkpoint_error(tmp_path):
    path = QLearning(N, 12, seed=0).save(tmp_path / "q")
    with pytest.raises(CheckpointError, match="expected a 'learner.option_pg'"):
        OptionPolicyGradient.load(path)
    with pytest.raises(CheckpointError, match="features"):
        LinearQLearning.load(LinearQLearning(OneHot(), N, 12).save(tmp_path / "lin"))
