"""Course reproductions that fit the test budget (the rest: skillworks course, results in the README), the
CartPole stability criterion and greedy evaluation, the course's metric rows, and the REINFORCE settings
the CartPole run uses (entropy bonus, gradient clipping, step decay, the value that ends a truncated return)."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from options.core.transition import Transition
from skillworks.experiments import course
from skills.gradients import Reinforce
from skills.policies import MLPPolicy

from conftest import Bandit, ConstantBaseline


@pytest.mark.slow
def test_particle_structured_policy_learns_far_sooner_than_unstructured():
    res = course.particle()
    structured, unstructured = res["lecture ES / structured"], res["lecture ES / unstructured"]
    assert np.median(structured) <= 400 and all(np.isfinite(structured[:4]))
    assert not any(np.isfinite(unstructured))          # not within the lecture's 30 iterations
    assert np.median(res["lq-CMA-ES / structured"]) <= 150
    assert np.median(res["lq-CMA-ES / structured"]) < np.median(res["lq-CMA-ES / unstructured"])


@pytest.mark.slow
def test_mountain_car_linear_policy_solved():
    res = course.mountaincar(seed=0)
    assert res["solved_at"] is not None and res["best_return"] > 90


@pytest.mark.slow
def test_cartpole_reinforce_meets_the_criterion_and_its_greedy_policy_stays_at_the_cap():
    res = course.cartpole(seed=0)
    assert 35 <= res["lean_mean_steps"] <= 50
    assert res["reinforce_first_500_at"] is not None
    assert res["reinforce_criterion_at"] == res["reinforce_episodes"] <= 1000
    assert res["reinforce_last_mean"] >= 475 and res["reinforce_greedy_mean"] >= 475


# ---------------------------------------------------------------------- the CartPole criterion
def brute_force_criterion(lengths, window, threshold):
    for n in range(window, len(lengths) + 1):
        if sum(lengths[n - window:n]) >= threshold * window:
            return n
    return None


def test_criterion_is_the_first_episode_whose_last_100_average_475():
    # k 500-step episodes among the last 100 after fifty 10-step ones: 500k + 10(100 − k) ≥ 47500 ⇔ k ≥ 95.
    assert course.criterion_episode([10] * 50 + [500] * 150) == 145
    assert course.criterion_episode([500] * 100) == 100
    assert course.criterion_episode([500] * 99) is None                      # fewer than 100 episodes
    assert course.criterion_episode([474] * 300) is None
    assert course.criterion_episode([475] * 100 + [0]) == 100               # the mean reaching 475 suffices
    assert course.CARTPOLE_SOLVED == 475.0


def test_criterion_matches_brute_force_on_random_lengths():
    rng = np.random.default_rng(0)
    for _ in range(20):
        lengths = rng.integers(400, 501, size=int(rng.integers(1, 60))).tolist()
        assert course.criterion_episode(lengths, window=10) == brute_force_criterion(lengths, 10, 475.0)


def test_criterion_bad_input():
    with pytest.raises(ValueError, match="window = 0: must be an integer ≥ 1"):
        course.criterion_episode([500] * 3, window=0)
    with pytest.raises(ValueError, match="window"):
        course.criterion_episode([500] * 3, window=2.5)
    with pytest.raises(ValueError, match="lengths must be a flat sequence"):
        course.criterion_episode([[500, 500]], window=1)
    with pytest.raises(ValueError, match="stop must be"):
        course.cartpole_reinforce(episodes=1, stop="never")


class LeanWhenGreedy:
    """Pushes toward the lean when asked for its deterministic action, away from it otherwise."""

    def predict(self, obs, mask=None, deterministic=True):
        lean = course.lean_policy(obs)
        return (lean if deterministic else 1 - lean), None


def test_greedy_evaluation_uses_the_deterministic_action():
    lean = course.mean_length(course.lean_policy, 20, seed=3)
    away = course.mean_length(lambda obs: 1 - course.lean_policy(obs), 20, seed=3)
    assert away < 20 < 35 <= lean                                           # the two policies differ plainly
    assert course.greedy_mean_length(LeanWhenGreedy(), 20, seed=3) == lean


def test_cartpole_report_keys_and_a_budget_that_ends_before_the_criterion():
    res = course.cartpole(episodes=5, seed=0)
    assert set(res) == {"lean_mean_steps", "reinforce_first_500_at", "reinforce_criterion_at", "reinforce_episodes",
                        "reinforce_last_mean", "reinforce_greedy_mean"}
    assert res["reinforce_episodes"] == 5 and res["reinforce_criterion_at"] is None
    assert 0 < res["reinforce_greedy_mean"] <= 500


# ---------------------------------------------------------------------- metric rows and TensorBoard
def test_result_rows_one_per_number():
    rows = course.result_rows("t", {"a": 2, "b": [1.0, float("inf")], "c": None, "d": True})
    assert rows == [{"task": "t", "metric": "a", "step": 0, "value": 2.0},
                    {"task": "t", "metric": "b", "step": 0, "value": 1.0},
                    {"task": "t", "metric": "b", "step": 1, "value": float("inf")},
                    {"task": "t", "metric": "d", "step": 0, "value": 1.0}]


def test_course_run_logs_each_task_as_tensorboard_scalars_once(tmp_path, monkeypatch):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    fake = {"lean_mean_steps": 42.0, "reinforce_criterion_at": 300, "reinforce_first_500_at": None}
    monkeypatch.setattr(course, "cartpole", lambda seed, progress: fake)
    config = course.CourseConfig(tasks=("cartpole",))
    course.run(config, tmp_path, progress=False)
    course.run(config, tmp_path, progress=False)                              # resumed: nothing logged twice
    events = sorted(tmp_path.glob("events.out.tfevents.*"))
    assert events
    acc = EventAccumulator(str(tmp_path), size_guidance={"scalars": 0})
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"task=cartpole/metric=lean_mean_steps/value", "task=cartpole/metric=reinforce_criterion_at/value",
            "task=cartpole/metric=seconds/value"} == tags
    assert [e.value for e in acc.Scalars("task=cartpole/metric=reinforce_criterion_at/value")] == [300.0]
    lines = (tmp_path / "metrics.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0] == "task,metric,step,value" and len(lines) == 4


# ---------------------------------------------------------------------- the REINFORCE settings
def params(policy):
    return torch.nn.utils.parameters_to_vector(list(policy.parameters())).detach().numpy().copy()


def test_step_decays_geometrically_per_update():
    learner = Reinforce(Bandit(), MLPPolicy(1, 3, seed=0), lr=0.1, lr_decay=0.5, episodes_per_update=2, seed=0)
    learner.learn(Bandit(), total_episodes=6)                                  # three updates
    assert learner.optimizer.param_groups[0]["lr"] == pytest.approx(0.1 * 0.5 ** 3)


def test_clipping_scales_the_step_to_the_norm_along_the_same_direction():
    steps = []
    for clip in (None, 1e-3):
        policy = MLPPolicy(1, 3, seed=0)
        before = params(policy)
        learner = Reinforce(Bandit(), policy, lr=1.0, optimizer="sgd", max_grad_norm=clip, seed=4)
        learner.learn(Bandit(), total_episodes=1)
        steps.append(params(policy) - before)
    free, clipped = steps
    assert np.linalg.norm(free) > 1e-2
    np.testing.assert_allclose(clipped, free * 1e-3 / np.linalg.norm(free), rtol=1e-4, atol=1e-12)


def test_entropy_bonus_lowers_the_loss_by_beta_times_the_summed_entropy():
    policy = MLPPolicy(1, 3, seed=1)
    ep = [Transition.step(np.ones(1), 0, 1.0, np.ones(1), 0.99, terminated=True)]
    plain = Reinforce(Bandit(), policy, seed=0).loss([ep, ep]).item()
    bonus = Reinforce(Bandit(), policy, ent_coef=0.3, seed=0).loss([ep, ep]).item()
    p = torch.softmax(policy.logits(torch.ones(1, 1, dtype=torch.float64))[0], -1).detach().numpy()
    entropy = -(p * np.log(p)).sum()
    assert bonus == pytest.approx(plain - 0.3 * (2 * entropy) / 2, rel=1e-12)      # β · Σ_t H / episodes


@pytest.mark.parametrize("value, baseline", [("baseline", ConstantBaseline(5.0)), (5.0, None),
                                             (5.0, ConstantBaseline(-2.0))])
def test_a_truncated_return_ends_with_the_truncation_value(value, baseline):
    """A truncated ``G_t`` gains ``γ^{T−t}·v`` (v = 5): the loss changes by ``−Σ_t log π(a_t|s_t)·γ^{T−t}·v``."""
    policy, gamma, v = MLPPolicy(1, 3, seed=2), 0.9, 5.0
    obs = np.ones(1)

    def loss_change(last_terminated):
        ep = [Transition.step(obs, 0, 1.0, obs, gamma),
              Transition.step(obs, 2, 0.5, obs, gamma, terminated=last_terminated, truncated=not last_terminated)]
        return np.diff([Reinforce(Bandit(), policy, gamma=gamma, baseline=baseline, truncation_value=tv,
                                  seed=0).loss([ep]).item() for tv in (None, value)])[0]

    logp = torch.log_softmax(policy.logits(torch.ones(1, 1, dtype=torch.float64))[0], -1).detach().numpy()
    assert loss_change(False) == pytest.approx(-(logp[0] * gamma ** 2 * v + logp[2] * gamma * v), rel=1e-12)
    assert loss_change(True) == 0.0                                            # a terminated return ends at 0


def test_the_settings_are_saved_and_learning_continues_identically(tmp_path):
    env = gym.make("CartPole-v1")
    learner = Reinforce(env, MLPPolicy(4, 2, hidden=(8,), seed=0), normalize_advantages=True, ent_coef=0.01,
                        max_grad_norm=0.5, lr_decay=0.9, truncation_value=100.0, seed=3).learn(env, total_episodes=3)
    other = Reinforce.load(learner.save(tmp_path / "pg"), env=copy.deepcopy(env))
    assert other.cfg == learner.cfg and other.optimizer.param_groups[0]["lr"] == pytest.approx(1e-2 * 0.9 ** 3)
    learner.learn(env, total_episodes=3)
    other.learn(other.env, total_episodes=3)
    assert np.array_equal(params(learner.policy), params(other.policy))


def test_bad_settings_name_the_parameter():
    with pytest.raises(ValueError, match="ent_coef must be ≥ 0, got -0.1"):
        Reinforce(Bandit(), MLPPolicy(1, 3), ent_coef=-0.1)
    with pytest.raises(ValueError, match="max_grad_norm must be > 0 or None, got 0"):
        Reinforce(Bandit(), MLPPolicy(1, 3), max_grad_norm=0)
    with pytest.raises(ValueError, match=r"lr_decay must lie in \(0, 1\], got 1.5"):
        Reinforce(Bandit(), MLPPolicy(1, 3), lr_decay=1.5)
    with pytest.raises(ValueError, match="truncation_value='baseline' needs a baseline"):
        Reinforce(Bandit(), MLPPolicy(1, 3), truncation_value="baseline")
    for bad in ("mean", True, float("inf")):
        with pytest.raises(ValueError, match="truncation_value must be None, 'baseline' or a finite number"):
            Reinforce(Bandit(), MLPPolicy(1, 3), truncation_value=bad)


def test_the_natural_task_flattens_to_metric_rows_with_unreached_levels_left_out(monkeypatch):
    from skillworks.experiments import course

    fake = {"threshold": -740.0, "window": 20, "budget": 1000, "seeds": [1, 2], "ratio": 30.0,
            "episodic NAC": {"episodes": [22.0, 20.0], "median": 21.0},
            "REINFORCE with baseline": {"episodes": [700.0, 640.0], "median": 670.0},
            "REINFORCE without baseline": {"episodes": [float("inf"), float("inf")], "median": float("inf")}}
    monkeypatch.setattr(course, "pendulum_nac_vs_reinforce", lambda seeds, progress: fake)
    flat = course.natural_pendulum(seed=0, seeds=2)
    assert flat["REINFORCE without baseline episodes"] == [None, None]
    rows = course.result_rows("natural", flat)
    assert {(r["metric"], r["step"], r["value"]) for r in rows} == {
        ("threshold", 0, -740.0), ("ratio", 0, 30.0), ("episodic NAC episodes", 0, 22.0),
        ("episodic NAC episodes", 1, 20.0), ("REINFORCE with baseline episodes", 0, 700.0),
        ("REINFORCE with baseline episodes", 1, 640.0)}


def test_the_course_knows_the_natural_and_seds_tasks():
    from skillworks.experiments.course import TASKS, CourseConfig

    assert {"natural", "seds"} <= set(TASKS)
    assert CourseConfig(tasks=("seds",)).tasks == ("seds",)
