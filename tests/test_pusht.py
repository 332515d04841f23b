"""PushT through options, against the env's own truth: success and coverage as gym-pusht computes them,
pushes and their model in closed form, the walk that never touches the block, the benchmark's figure lines."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("gym_pusht", reason="PushT needs the pusht extra (gym-pusht)")

from skillworks.tasks.pusht.learning import PushTConfig, learn_and_evaluate  # noqa: E402
from skillworks.tasks.pusht.motion import MotionConfig, PushSkill, outline, push_set  # noqa: E402
from skillworks.tasks.pusht.options import push_env  # noqa: E402
from skillworks.tasks.pusht.planner import PushModel, PushPlanner, pose_cost  # noqa: E402
from skillworks.tasks.pusht.world import SUCCESS, block_shape, coverage, make_world, to_world  # noqa: E402


@pytest.mark.parametrize("shape", ["T", "L"])
def test_coverage_and_success_are_the_envs_own(shape):
    env = make_world(shape)
    block = block_shape(env)
    rng = np.random.default_rng(0)
    seen = set()
    for episode in range(6):
        if episode % 2:                          # the block placed on the goal: the env's success, first step
            state = np.array([60.0, 60.0, *block.goal])
            obs, _ = env.reset(seed=episode, options={"reset_to_state": state})
            state[2:4] += block.goal[:2] - obs[2:4]      # the env turns the block about its centre of mass
            obs, _ = env.reset(seed=episode, options={"reset_to_state": state})
        else:
            obs, _ = env.reset(seed=episode)
        for _ in range(15):
            obs, reward, terminated, truncated, info = env.step(rng.uniform(0, 512, 2))
            assert coverage(block, obs[2:5]) == pytest.approx(info["coverage"], abs=1e-12)
            assert terminated == info["is_success"] == (info["coverage"] > SUCCESS)
            assert reward == pytest.approx(min(1.0, info["coverage"] / SUCCESS))
            seen.add(bool(terminated))
            if terminated:
                break
    assert seen == {True, False}


def test_the_shape_is_read_from_the_env_and_placed_by_its_pose():
    block = block_shape(make_world())
    assert block.area == pytest.approx(120 * 30 + 30 * 90) and block.agent_radius == 15.0
    assert block.goal.tolist() == pytest.approx([256, 256, np.pi / 4])
    assert to_world(np.array([[1.0, 0.0]]), np.array([10.0, 20.0, np.pi / 2]))[0] == pytest.approx([10.0, 21.0])
    assert pose_cost(block, block.goal) == pytest.approx(0.0)


def test_pushes_start_on_the_outline_and_point_into_the_block():
    from shapely.geometry import Point

    block = block_shape(make_world())
    body = outline(block)
    pushes = push_set(block, n_contacts=12, angles=(0.0,), depths=(5.0,))
    assert 0 < len(pushes) <= 12
    for push in pushes:
        c, u = np.array(push.contact), np.array(push.direction)
        assert body.exterior.distance(Point(*c)) < 1e-6 and np.linalg.norm(u) == pytest.approx(1.0)
        assert body.contains(Point(*(c + 1.0 * u))) and not body.contains(Point(*(c - 1.0 * u)))


def test_the_model_is_a_rigid_motion_in_the_blocks_frame():
    model = PushModel(2)
    before, after = np.array([100.0, 100.0, 0.3]), np.array([110.0, 95.0, 0.5])
    model.update(1, before, after)
    assert model.predict(before, np.array(1)) == pytest.approx(after)
    other = np.array([300.0, 200.0, -1.0])                   # the same push elsewhere moves the block alike
    moved = model.predict(other, np.array(1))
    assert PushModel.displacement(other, moved) == pytest.approx(PushModel.displacement(before, after))
    assert np.hypot(*(moved[:2] - other[:2])) == pytest.approx(np.hypot(10.0, -5.0))
    model.update(1, before, before)                          # a running mean
    assert model.mean[1] == pytest.approx(PushModel.displacement(before, after) / 2) and model.count.tolist() == [0, 2]


def test_the_planner_takes_the_push_the_model_says_reaches_the_goal():
    env, block, pushes = push_env(world=make_world(max_episode_steps=40))
    planner = PushPlanner(env, explore=0, seed=0)
    start = np.array([200.0, 300.0, 0.0])
    goal_push, detour = 7, 3
    planner.model.update(goal_push, start, block.goal)
    planner.model.update(detour, start, start + np.array([5.0, 0.0, 0.0]))
    assert planner.plan(np.array([0.0, 0.0, *start])) == goal_push


def test_the_walk_never_touches_the_block_and_the_press_moves_it():
    env = make_world()
    block = block_shape(env)
    pushes = push_set(block)
    rng = np.random.default_rng(1)
    moved = 0
    corners = [(40.0, 40.0), (470.0, 40.0), (40.0, 470.0), (470.0, 470.0)]
    for trial in range(6):                       # the block clear of the walls (the env pushes it out of them)
        state = [*corners[trial % 4], *rng.uniform(226, 286, 2), rng.uniform(-np.pi, np.pi)]
        obs, _ = env.reset(seed=trial, options={"reset_to_state": state})
        skill = PushSkill(block, pushes[int(rng.integers(len(pushes)))], MotionConfig())
        skill.reset(obs)
        start, steps = obs[2:5].copy(), 0
        while not skill.done and steps < 80:
            action = skill.act(obs)
            if skill.phase == "walk":
                assert obs[2:5] == pytest.approx(start, abs=1e-9)
            assert env.action_space.contains(action)
            obs = env.step(action)[0]
            steps += 1
        assert skill.done
        moved += int(np.abs(obs[2:5] - start).max() > 0.5)
    assert moved >= 4


def test_learning_is_reproducible_and_counts_every_step():
    config = PushTConfig(learn_steps=300, explore=10, eval_episodes=1, seed=3)
    a, b = learn_and_evaluate(config), learn_and_evaluate(config)
    for key in ("env_steps", "success", "mean_steps", "mean_max_coverage", "train_episodes"):
        assert a[key] == b[key]
    assert a["env_steps"] == 300


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ValueError, match="shape"):
        make_world("X")
    with pytest.raises(ValueError, match="learn_steps"):
        PushTConfig(learn_steps=0)
    with pytest.raises(ValueError, match="seed"):
        PushTConfig(seed=2_000_000)
    with pytest.raises(ValueError, match="gap"):
        MotionConfig(gap=float("nan"))


def test_the_quick_benchmark_prints_every_figure(capsys):
    from benchmarks import bench_pusht

    bench_pusht.main(["--quick"])
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    assert [line["figure"] for line in lines] == ["pusht_success", "pusht_mean_steps", "pusht_env_steps",
                                                  "pusht_mean_max_coverage", "pusht_other_shape_success"]
    for line in lines:
        assert {"figure", "value", "unit", "peer", "peer_value", "ratio", "label"} <= set(line)
    assert 0.0 <= lines[0]["value"] <= 1.0 and lines[0]["recorded_peer_value"] == 0.638
