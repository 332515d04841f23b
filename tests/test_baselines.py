"""skillworks.baselines: flat PPO/SAC success on a tiny 1-D reach task, and the matched-budget rule."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from skillworks.baselines import (BudgetReport, flat_seeds, flat_success, greedy_evaluation,  # noqa: E402
                                  flat_budget, matched_budget)

PPO_SMALL = {"n_steps": 256, "batch_size": 64}


class Reach(gym.Env):
    """A point on a line starts in [-0.5, 0.5] and moves by 0.25·u per step; the episode terminates at x ≥ 1
    (20 steps at most).  Reward: the progress ``x' − x``.  ``info`` sets ``is_success`` only when asked."""

    def __init__(self, discrete: bool = False, report: bool = False):
        self.observation_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
        self.action_space = gym.spaces.Discrete(2) if discrete else gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.discrete, self.report = discrete, report

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = float(self.np_random.uniform(-0.5, 0.5)), 0
        return np.array([self.x], np.float32), {}

    def step(self, action):
        u = 2.0 * int(action) - 1.0 if self.discrete else float(np.clip(np.asarray(action).ravel()[0], -1, 1))
        old, self.t = self.x, self.t + 1
        self.x = float(np.clip(self.x + 0.25 * u, -2.0, 2.0))
        terminated = self.x >= 1.0
        info = {"is_success": False} if self.report else {}
        return np.array([self.x], np.float32), self.x - old, terminated, self.t >= 20 and not terminated, info


class Constant:
    """A model that always plays ``action`` (the ``predict`` interface of stable-baselines3)."""

    def __init__(self, action):
        self.action = action

    def predict(self, obs, deterministic=True):
        return np.repeat(np.asarray([self.action], np.float32), len(obs), axis=0), None


def test_greedy_success_is_termination_or_the_envs_own_flag():
    starts = []
    for i in range(7):
        env = Reach()
        env.reset(seed=i)
        starts.append(env.x)
    success, mean_return = greedy_evaluation(Constant([1.0]), Reach, 7, 0)   # always right: x = 1 in ≤ 6 steps
    assert success == 1.0                                                     # return: 0.25 per step taken
    assert mean_return == pytest.approx(np.mean([0.25 * np.ceil((1.0 - x) / 0.25) for x in starts]), abs=1e-9)
    success, mean_return = greedy_evaluation(Constant([-1.0]), Reach, 7, 0)  # always left: truncated at 20 steps
    assert success == 0.0 and mean_return == pytest.approx(np.mean([-2.0 - x for x in starts]), abs=1e-5)
    assert greedy_evaluation(Constant([1.0]), lambda: Reach(report=True), 7, 0)[0] == 0.0  # info["is_success"] wins


def test_trained_ppo_reaches_and_reports_its_budget():
    result = flat_success(Reach, "ppo", 2048, seed=0, eval_episodes=20, checkpoints=2, **PPO_SMALL)
    assert {"success", "steps", "train_s", "seed", "algo", "budget", "curve"} <= set(result)
    assert result["algo"] == "ppo" and result["seed"] == 0 and result["budget"] == 2048
    assert result["steps"] == 2048 and result["train_s"] > 0
    assert [c[0] for c in result["curve"]] == [1024, 2048] and result["curve"][-1][1] == result["success"]
    assert result["success"] >= 0.9                                 # an untrained policy scores 0 (test below)
    again = flat_success(Reach, "ppo", 2048, seed=0, eval_episodes=20, checkpoints=2, **PPO_SMALL)
    assert (again["curve"], again["return"]) == (result["curve"], result["return"])   # one seed, one run


def test_untrained_ppo_fails_and_rollouts_are_whole():
    result = flat_success(Reach, "ppo", 100, seed=1, eval_episodes=10, **PPO_SMALL)
    assert result["steps"] == 256 and result["budget"] == 100          # one whole rollout of n_steps
    assert result["success"] == 0.0


def test_sac_runs_seeded_on_a_box_and_refuses_a_discrete_action_space():
    kwargs = {"learning_starts": 50, "batch_size": 32}
    first = flat_success(Reach, "sac", 120, seed=3, eval_episodes=5, **kwargs)
    assert first["algo"] == "sac" and first["steps"] == 120 and 0.0 <= first["success"] <= 1.0
    again = flat_success(Reach, "sac", 120, seed=3, eval_episodes=5, **kwargs)
    other = flat_success(Reach, "sac", 120, seed=4, eval_episodes=5, **kwargs)
    assert again["return"] == first["return"] != other["return"]       # the seed, and only the seed, decides
    with pytest.raises(ValueError, match=r"'sac' needs a continuous Box action space, got Discrete\(2\)"):
        flat_success(lambda: Reach(discrete=True), "sac", 100, seed=0)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"total_steps": 0}, "total_steps = 0: must be an integer ≥ 1"),
    ({"total_steps": 10.5}, "total_steps = 10.5: must be an integer ≥ 1"),
    ({"total_steps": True}, "total_steps = True: must be an integer ≥ 1"),
    ({"eval_episodes": 0}, "eval_episodes = 0: must be an integer ≥ 1"),
    ({"seed": -1}, "seed = -1: must be an integer ≥ 0"),
    ({"algo": "dqn"}, r"algo must be one of \['ppo', 'sac'\], got 'dqn'"),
    ({"checkpoints": 0}, "checkpoints = 0: must be an integer ≥ 1"),
])
def test_flat_success_refuses_bad_input(kwargs, match):
    args = {"make_env": Reach, "algo": "ppo", "total_steps": 100, "seed": 0} | kwargs
    with pytest.raises(ValueError, match=match):
        flat_success(**args)


def test_matched_budget_is_factor_times_the_hierarchy():
    assert matched_budget(101_234) == 1_012_340
    assert matched_budget(5_000, factor=3) == 15_000
    assert matched_budget(np.int64(7), np.int64(2)) == 14
    for bad, match in ((0, "hierarchy_steps = 0: must be an integer ≥ 1"),
                       (-5, "hierarchy_steps = -5: must be an integer ≥ 1"),
                       (2.5, "hierarchy_steps = 2.5: must be an integer ≥ 1")):
        with pytest.raises(ValueError, match=match):
            matched_budget(bad)
    with pytest.raises(ValueError, match="factor = 0: must be an integer ≥ 1"):
        matched_budget(10, factor=0)


def test_budget_report_adds_the_parts_and_checks_the_sums():
    report = BudgetReport.matched(96_000, 5_123)
    assert report == BudgetReport(101_123, 96_000, 5_123, 1_011_230, 10)
    assert report.as_dict() == {"hierarchy_steps": 101_123, "skill_steps": 96_000, "high_level_steps": 5_123,
                                "flat_steps": 1_011_230, "factor": 10, "counts": "pipeline"}
    assert BudgetReport.matched(0, 40, factor=2).flat_steps == 80     # skills given for free: no skill steps
    with pytest.raises(ValueError, match="hierarchy_steps must equal skill_steps \\+ high_level_steps = 30"):
        BudgetReport(31, 10, 20, 310, 10)
    with pytest.raises(ValueError, match="flat_steps must equal factor \\* hierarchy_steps = 300"):
        BudgetReport(30, 10, 20, 301, 10)
    with pytest.raises(ValueError, match="skill_steps = -1: must be an integer ≥ 0"):
        BudgetReport.matched(-1, 5)
    with pytest.raises(ValueError, match="hierarchy_steps = 0: must be an integer ≥ 1"):
        BudgetReport.matched(0, 0)


def test_the_high_level_rule_counts_the_skills_as_given():
    report = BudgetReport.matched(96_000, 5_123, counts="high_level")
    assert report == BudgetReport(101_123, 96_000, 5_123, 51_230, 10, "high_level")
    assert report.rule == "10x high level (skills counted as given)"
    assert BudgetReport.matched(96_000, 5_123).rule == "10x (skill training + high level)"
    with pytest.raises(ValueError, match="flat_steps must equal factor \\* high_level_steps = 50"):
        BudgetReport(30, 25, 5, 300, 10, "high_level")
    with pytest.raises(ValueError, match="high_level_steps = 0: must be an integer ≥ 1"):
        BudgetReport.matched(10, 0, counts="high_level")
    with pytest.raises(ValueError, match=r"counts must be one of \['pipeline', 'high_level'\], got 'all'"):
        BudgetReport.matched(10, 5, counts="all")


def test_flat_seeds_in_processes_equal_the_serial_runs():
    serial = flat_seeds(Reach, "ppo", 256, [0, 1], eval_episodes=4, n_steps=128, batch_size=64)
    assert [r["seed"] for r in serial] == [0, 1]
    pooled = flat_seeds(Reach, "ppo", 256, [0, 1], eval_episodes=4, workers=2, n_steps=128, batch_size=64)
    assert [(r["seed"], r["curve"]) for r in pooled] == [(r["seed"], r["curve"]) for r in serial]
    with pytest.raises(ValueError, match=r"seeds must name at least one seed, got \[\]"):
        flat_seeds(Reach, "ppo", 256, [])



def test_flat_budget_is_the_one_rule_for_every_task():
    steps, keys = flat_budget(110_040, 5_156, full=True)
    assert steps == 1_151_960 == keys["flat_steps"]
    assert keys == {"hierarchy_steps": 115_196, "skill_steps": 110_040, "high_level_steps": 5_156,
                    "flat_steps": 1_151_960, "factor": 10, "counts": "pipeline",
                    "budget_rule": "10x (skill training + high level)"}
    steps, keys = flat_budget(110_040, 5_156, full=False)
    assert steps == 51_560 and keys["budget_rule"] == "10x high level (skills counted as given)"
    steps, keys = flat_budget(110_040, 5_156, full=False, flat_steps=2000)
    assert steps == 2000 == keys["flat_steps"] and keys["rule_flat_steps"] == 51_560
    assert keys["budget_rule"] == "fixed by the caller" and keys["hierarchy_steps"] == 115_196
    with pytest.raises(ValueError, match="flat_steps = -3: must be an integer ≥ 1"):
        flat_budget(1, 1, full=True, flat_steps=-3)
