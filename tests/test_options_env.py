"""OptionsEnv: SMDP transitions against hand computations on a chain, check_env, masks, learners on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from options.abstraction import OneHot, RBFFeatures, RoomAbstraction
from options.core.checkpoint import CheckpointError
from options.env import OptionsEnv
from options.execution import RunawayOptionError
from options.learners import SARSA, LinearQLearning, QLearning
from options.option import InitiationError, Option
from options.gradient import OptionPolicyGradient
from options.core.representations import Tabular
from options.smdp import evaluate, run_decisions
from options.core.values import TD0, MonteCarlo
from options.regions import hallway_regions, predicate
from worlds.layouts import FOUR_ROOMS as L

GAMMA = 0.9


class Chain(gym.Env):
    """States 0..n−1, actions left/right (deterministic), reward +1 on entering n−1 (terminal); 40-step limit."""

    def __init__(self, n: int = 10):
        self.n = n
        self.observation_space = gym.spaces.Box(0.0, n - 1.0, (1,), np.float32)
        self.action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s, self.t = 0, 0
        return np.array([self.s], np.float32), {}

    def step(self, a):
        self.s = min(max(self.s + (1 if a == 1 else -1), 0), self.n - 1)
        self.t += 1
        done = self.s == self.n - 1
        return np.array([self.s], np.float32), float(done), done, self.t >= 40 and not done, {}


def chain_options():
    """'right to the next multiple of 3' (starts anywhere), 'left 1' (not at 0), 'right 1'."""
    at = lambda o: int(o[0])                                                       # noqa: E731
    return [Option("right to x3", lambda o: 1, termination=lambda o: at(o) % 3 == 0),
            Option("left 1", lambda o: 0, initiation=predicate("not at 0", lambda o: at(o) > 0), time_limit=1),
            Option("right 1", lambda o: 1, time_limit=1)]


class ChainState:
    """The chain position as an integer state (an abstraction with ``n_states``)."""

    n_states = 10
    observation_space = gym.spaces.Discrete(10)

    def __call__(self, o):
        return int(o[0])


class _Index:
    """Integer states as themselves (the one-hot features of the tabular learner)."""

    n_states = 10

    def __call__(self, s):
        return int(s)


def test_step_returns_the_smdp_transition_of_spec_2():
    env = OptionsEnv(Chain(), chain_options(), GAMMA)
    obs, info = env.reset(seed=0)
    assert info["action_mask"].tolist() == [True, False, True]
    obs, r, term, trunc, info = env.step(0)                  # 0 -> 3: k = 3, no reward
    assert obs[0] == 3 and env.transition.k == 3 and r == 0.0 and np.isclose(env.transition.discount, GAMMA ** 3)
    assert not {"k", "discount", "discounted_return"} & set(info)      # one channel: no copies in info
    env.step(0)                                              # 3 -> 6
    obs, r, term, trunc, info = env.step(0)                  # 6 -> 9: goal on the 3rd step
    assert term and not trunc and env.transition.k == 3 and env.transition.terminated
    assert np.isclose(r, GAMMA ** 2) and env.transition.reward == r and env.transition.discount == 0.0
    assert info["primitive_return"] == 1.0
    assert info["steps"] == 9 and not info["action_mask"].any()


def test_the_env_exposes_the_exact_transition_and_the_primitive_trace():
    env = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    env.reset(seed=0)
    env.step(0)
    env.step(0)
    env.step(0)                                              # 6 -> 9, reward 1 on the 3rd primitive step
    t = env.transition
    assert (t.obs, t.action, t.next_obs, t.k, t.terminated, t.truncated) == (6, 0, 9, 3, True, False)
    assert np.isclose(t.reward, GAMMA ** 2) and t.discount == 0.0
    assert [int(s.obs[0]) for s in env.trace] == [6, 7, 8]   # world observations, one per primitive step
    assert [s.reward for s in env.trace] == [0.0, 0.0, 1.0] and env.trace[-1].terminated


def test_rejected_option_leaves_a_zero_step_transition():
    env = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    env.reset(seed=0)
    env.step(1)                                              # 'left 1' cannot start at 0
    t = env.transition
    assert (t.obs, t.next_obs, t.k, t.discount, t.reward) == (0, 0, 0, 1.0, 0.0) and env.trace == []


def test_execute_budget_cuts_the_option_and_truncates():
    env = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    env.reset(seed=0)
    obs, r, term, trunc, info = env.execute(0, max_steps=2)  # 'right to x3' needs 3 steps
    assert obs == 2 and trunc and not term and env.transition.k == 2 and env.transition.truncated
    assert np.isclose(env.transition.discount, GAMMA ** 2)   # a cut is not a termination: it bootstraps
    with pytest.raises(ValueError, match="max_steps"):
        env.execute(0, max_steps=0)


def test_a_budget_spent_as_the_option_ends_truncates_its_transition():
    # 'right 1' ends on its own time limit after 1 step; a budget of exactly 1 step cuts the episode there too
    env = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    env.reset(seed=0)
    obs, r, term, trunc, info = env.execute(2, max_steps=1)
    assert obs == 1 and trunc and not term and env.transition.truncated and env.transition.k == 1
    obs, r, term, trunc, info = env.execute(0, max_steps=2)  # 'right to x3' from 1 ends (β) at 3 as the budget does
    assert obs == 3 and trunc and env.transition.truncated
    env.reset(seed=0)
    env.execute(2, max_steps=2)                              # the option ends before the budget: not a cut
    assert not env.transition.truncated and env.transition.k == 1


def cut_episode() -> tuple[list, dict]:
    """One episode of 'right 1' (time limit 1) under a 3-step budget: 0 → 1 → 2 → 3, cut at 3 (not terminal)."""
    env = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    seen = []

    def observe(t, next_mask, done, trace):
        seen.append(t)
        return None if done else 2

    stats = run_decisions(env, lambda obs, mask: 2, observe, seed=0, max_steps=3)
    return seen, stats


def test_an_episode_cut_by_run_decisions_hands_learners_a_truncated_transition():
    seen, stats = cut_episode()
    assert [(t.obs, t.next_obs, t.k) for t in seen] == [(0, 1, 1), (1, 2, 1), (2, 3, 1)]
    assert stats["truncated"] and not stats["success"] and stats["steps"] == 3
    assert [t.truncated for t in seen] == [False, False, True] and not any(t.terminated for t in seen)


def test_monte_carlo_bootstraps_a_cut_episode_from_the_value_of_where_it_was_cut():
    seen, _ = cut_episode()
    c = 5.0
    mc = MonteCarlo(Tabular(10), alpha=1.0)
    mc.representation.weights[3] = c                         # v(3), the state the episode was cut in
    for t in seen:
        mc.update(t)
    assert mc.value(2) == pytest.approx(GAMMA * c)           # G = 0 + γ v(3), not 0 (a terminal cut)
    assert mc.value(0) == pytest.approx(GAMMA ** 3 * c)


def test_the_option_policy_gradient_bootstraps_a_cut_episode_from_its_baseline():
    seen, _ = cut_episode()
    b = 2.0
    learner = OptionPolicyGradient(3, 10, baseline=TD0(Tabular(10, initial=b), alpha=0.5), seed=0)
    adv = learner.update_episode(seen, [None] * 3)            # advantages from the baseline before its update
    assert adv == pytest.approx([GAMMA ** 3 * b - b, GAMMA ** 2 * b - b, GAMMA * b - b])   # G_t = γ^{3−t} v(3) − v(s_t)


def test_a_never_terminating_option_raises_the_cap_error_naming_it():
    forever = Option("pace forever", lambda o: int(o[0]) % 2)        # right at even, left at odd: never ends
    env = OptionsEnv(Chain(), [forever], GAMMA, max_option_steps=500)
    world = env.env
    world.step = lambda a, step=world.step: step(a)[:3] + (False, {})  # no time limit either
    env.reset(seed=0)
    with pytest.raises(RunawayOptionError, match=r"option 'pace forever' ran 500 primitive steps.*max_option_steps=500"):
        env.step(0)
    env = OptionsEnv(Chain(), [forever], GAMMA)                        # the default cap
    env.env.step = world.step
    env.reset(seed=0)
    with pytest.raises(RunawayOptionError, match="max_option_steps=10000"):
        env.step(0)


def test_option_terminations_draw_from_a_stream_apart_from_the_world():
    """``reset(seed=s)`` seeds the world with ``s`` and the termination generator with ``[s, 1]``."""
    env = OptionsEnv(Chain(), chain_options(), GAMMA)
    env.reset(seed=7)
    assert env.np_random.random() == np.random.default_rng([7, 1]).random()
    assert env.env.np_random.random() == np.random.default_rng(7).random()


def test_sum_reward_and_truncation_by_decisions_and_steps():
    env = OptionsEnv(Chain(), chain_options(), GAMMA, reward="sum", max_decisions=2)
    env.reset(seed=0)
    assert not env.step(2)[3]
    assert env.step(2)[3]                                    # second decision truncates
    env = OptionsEnv(Chain(), chain_options(), GAMMA, max_steps=4)
    env.reset(seed=0)
    env.step(0)
    obs, r, term, trunc, info = env.step(0)                  # cut after 1 of 3 steps
    assert trunc and not term and env.transition.k == 1 and env.transition.truncated and obs[0] == 4


def test_invalid_options_are_ignored_or_raise():
    env = OptionsEnv(Chain(), chain_options(), GAMMA, invalid_penalty=-0.5)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(1)
    assert obs[0] == 0 and r == -0.5 and env.transition.k == 0 and info["invalid_option"]
    env = OptionsEnv(Chain(), chain_options(), GAMMA, invalid_action="raise")
    env.reset(seed=0)
    with pytest.raises(InitiationError, match="option 'left 1' cannot start"):
        env.step(1)
    with pytest.raises(ValueError, match="not an option index"):
        env.step(3)


@pytest.mark.parametrize("kwargs, match", [
    ({"options": []}, "at least one option"),
    ({"gamma": 0.0}, "gamma"),
    ({"reward": "mean"}, "reward"),
    ({"invalid_action": "skip"}, "invalid_action"),
    ({"max_decisions": 0}, "max_decisions"),
    ({"max_option_steps": 0}, "max_option_steps"),
    ({"max_steps": 300.0}, r"OptionsEnv: max_steps = 300.0: must be an integer in \[1, 1073741824\] or None"),
    ({"max_decisions": True}, r"OptionsEnv: max_decisions = True: must be an integer in \[1, 1073741824\] or None"),
    ({"observation": lambda o: o}, "observation_space"),
])
def test_bad_arguments(kwargs, match):
    args = {"env": Chain(), "options": chain_options(), "gamma": GAMMA} | kwargs
    with pytest.raises((ValueError, TypeError), match=match):
        OptionsEnv(**args)


def test_smdp_q_learning_through_the_env_reaches_the_exact_option_values():
    """Deterministic chain, α = 1, ε = 1: Q converges to Q* of the options, computed by hand."""
    env = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    q = QLearning(10, 3, alpha=1.0, epsilon=1.0, seed=0).learn(env, total_episodes=300)
    v = {9: 0.0}                                             # V*(s): reward 1 on entering 9, γ per step
    for s in range(8, -1, -1):
        v[s] = GAMMA ** (9 - s - 1)
    q_right_x3 = {s: GAMMA ** (9 - s - 1) for s in range(9)}        # running right is optimal from anywhere
    for s in range(9):
        assert np.isclose(q.q[s, 0], q_right_x3[s]), s
        assert np.isclose(q.q[s, 2], v[s]), s
        if s > 0:
            assert np.isclose(q.q[s, 1], GAMMA * v[s - 1]), s
    ev = evaluate(q, env, 3, deterministic=True)
    assert all(e["success"] for e in ev) and ev[0]["steps"] == 9


def test_sarsa_runs_through_the_env():
    env = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    hist = SARSA(10, 3, alpha=0.5, epsilon=0.1, seed=1).learn(env, total_episodes=30).episode_stats
    assert len(hist) == 30 and hist[-1]["success"]


def test_linear_q_with_one_hot_features_is_the_tabular_learner(tmp_path):
    env_a = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    env_b = OptionsEnv(Chain(), chain_options(), GAMMA, observation=ChainState())
    tab = QLearning(10, 3, alpha=0.3, epsilon=0.2, seed=4)
    onehot = OneHot(_Index())
    lin = LinearQLearning(onehot, 10, 3, alpha=0.3, epsilon=0.2, seed=4)
    ha = tab.learn(env_a, total_episodes=40).episode_stats
    hb = lin.learn(env_b, total_episodes=40).episode_stats
    assert [h["steps"] for h in ha] == [h["steps"] for h in hb]
    assert np.allclose(tab.q, lin.weights)
    path = lin.save(tmp_path / "lin")
    back = LinearQLearning.load(path, features=onehot)
    assert np.array_equal(back.weights, lin.weights)
    assert [back.act(s) for s in range(10)] == [lin.act(s) for s in range(10)]
    with pytest.raises(CheckpointError, match="needs features"):
        LinearQLearning.load(path)


# ---------------------------------------------------------------- the four rooms
def straight_line_options(time_limit: int = 60):
    """Hallway options whose policy heads straight for the target hallway's centre (no trained skill)."""
    out = []
    for room, target, init, term in hallway_regions(L):
        gx, gy = target[1] + 0.5, L.height - target[0] - 0.5

        def act(o, gx=gx, gy=gy):
            d = np.array([gx - o[0], gy - o[1]])
            return (d / max(1.0, float(np.hypot(*d)))).astype(np.float32)

        out.append(Option(f"room {room} -> hallway {target}", act, init, term, time_limit))
    return out


@pytest.fixture
def four_rooms():
    from worlds.four_rooms import FourRoomsEnv
    return lambda **kw: OptionsEnv(FourRoomsEnv(max_episode_steps=300), straight_line_options(), 0.99, **kw)


def test_check_env_passes_on_the_four_rooms(four_rooms):
    check_env(four_rooms(), skip_render_check=True)
    check_env(four_rooms(observation=RoomAbstraction(L)), skip_render_check=True)
    check_env(four_rooms(observation=RBFFeatures(L)), skip_render_check=True)


def test_action_masks_are_the_initiation_sets(four_rooms):
    env = four_rooms(observation=RoomAbstraction(L))
    s, info = env.reset(seed=3)
    assert np.array_equal(env.action_masks(), [o.initiation(env.world_obs) for o in env.options])
    assert env.action_masks().sum() == 2                      # two hallways per room in the four rooms
    s2, r, term, trunc, info = env.step(int(np.flatnonzero(env.action_masks())[0]))
    assert s2 >= 4 or term                                    # the option stops at a hallway (states 4..7)


def test_maskable_ppo_runs_on_the_options_env(four_rooms):
    from sb3_contrib import MaskablePPO
    env = four_rooms(observation=RBFFeatures(L))
    model = MaskablePPO("MlpPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0, verbose=0)
    model.learn(64)
    obs, _ = env.reset(seed=1)
    a, _ = model.predict(obs, action_masks=env.action_masks(), deterministic=True)
    assert env.action_masks()[int(a)]


def test_dqn_runs_on_the_options_env():
    from stable_baselines3 import DQN
    env = OptionsEnv(Chain(), chain_options(), GAMMA, max_decisions=20)
    model = DQN("MlpPolicy", env, learning_starts=10, buffer_size=200, seed=0, verbose=0)
    model.learn(60)
    a, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(a))


def test_the_transition_reaches_a_learner_behind_wrappers():
    import gymnasium as gym
    env = gym.wrappers.RecordEpisodeStatistics(OptionsEnv(Chain(), chain_options(), GAMMA))
    env.reset(seed=0)
    obs, r, term, trunc, _ = env.step(0)
    t = env.get_wrapper_attr("transition")
    assert (t.k, t.reward, t.terminated, t.truncated) == (3, r, term, trunc) and t.next_obs[0] == obs[0] == 3
