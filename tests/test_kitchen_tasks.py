"""Kitchen tasks whose order matters: the rules on hand-made states, the generator, honest masks, the contract."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import worlds  # noqa: F401  (registers the worlds)
from skillworks.tasks.kitchen.order import TaskView, order_high_level_env, order_world, rank_policy
from options.smdp import run_decisions
from skillworks.tasks.kitchen.skills import load_skills
from worlds.kitchen import KITCHEN
from worlds.kitchen_tasks import (BLOCKER_CELL, DOORWAY, HARD_TASKS, REGIONS, KitchenOrderEnv, KitchenTask,
                                  draw_targets, make_task, order_probability, target_draws)

ROOT = Path(__file__).resolve().parent.parent
SINK, SHELF, BIN = (REGIONS.index(r) for r in ("sink", "shelf", "bin"))


# ------------------------------------------------------------------ the rules on hand-made states
def test_stacking_needs_the_larger_dishes_of_the_same_target_first():
    task = KitchenTask(3, 0, (0, 1, 2))                       # dish 0 the largest
    targets = (SINK, SINK, BIN)
    assert task.violation(1, targets, [False, False, False], doorway_clear=True) == "order"
    assert task.violation(1, targets, [True, False, False], doorway_clear=True) is None
    assert task.violation(2, targets, [False, False, False], doorway_clear=True) is None   # alone on the bin
    assert task.violation(0, targets, [False, False, False], doorway_clear=False) is None  # no blocking at d = 0
    assert task.precedes(2, targets).tolist() == [False, False, False]


def test_blocking_refuses_the_shelf_while_the_doorway_is_occupied():
    task = KitchenTask(3, 1, (2, 0, 1))                       # dish 1 the largest: the blocker
    assert task.blocker == 1
    targets = (SHELF, SINK, BIN)
    assert task.violation(0, targets, [False, False, False], doorway_clear=False) == "blocked"
    assert task.violation(0, targets, [False, False, False], doorway_clear=True) is None
    assert task.violation(2, targets, [False, False, False], doorway_clear=False) is None  # the bin has no door


def test_nesting_needs_every_larger_dish_first_whatever_the_targets():
    task = KitchenTask(3, 2, (1, 2, 0))
    targets = (SINK, SHELF, BIN)
    assert task.order == (2, 0, 1)
    assert task.violation(0, targets, [False, False, False], doorway_clear=True) == "order"
    assert task.violation(0, targets, [False, False, True], doorway_clear=True) is None
    assert task.violation(1, targets, [True, False, False], doorway_clear=True) == "order"


@pytest.mark.parametrize("difficulty", [0, 1, 2])
def test_the_rank_order_obeys_every_rule_for_every_target_draw(difficulty):
    task = make_task(4, difficulty, 7)
    for targets in itertools.product(range(len(REGIONS)), repeat=4):
        placed = np.zeros(4, dtype=bool)
        for dish in task.order:
            clear = dish == task.blocker or task.blocker is None or bool(placed[task.blocker])
            assert task.violation(dish, targets, placed, clear) is None
            placed[dish] = True


def test_order_probability_matches_closed_forms():
    # nesting: one order of n! is right
    assert order_probability(3, 2) == pytest.approx(1 / 6)
    assert order_probability(4, 2) == pytest.approx(1 / 24)
    # stacking, 3 dishes: all targets distinct with probability 6·4·2 / (6·5·4) = 0.4 (no constraint), else one
    # pair in the right order with probability 1/2
    assert order_probability(3, 0) == pytest.approx(0.4 + 0.6 / 2)
    assert order_probability(6, 0) == pytest.approx(1 / 8)      # three pairs, each in order


# ------------------------------------------------------------------ the generator
def test_tasks_and_targets_are_seeded():
    a, b = make_task(5, 1, 3), make_task(5, 1, 3)
    assert a == b and sorted(a.rank) == list(range(5))
    assert len({make_task(5, 1, s).rank for s in range(20)}) > 5
    t = draw_targets(6, np.random.default_rng(0))
    assert np.bincount(t, minlength=3).tolist() == [2, 2, 2]
    for s in range(50):
        assert np.bincount(draw_targets(5, np.random.default_rng(s)), minlength=3).max() <= 2


_PROBE = ("import json, worlds.kitchen_tasks as k; e = k.KitchenOrderEnv(5, 1, 4); o, _ = e.reset(seed=11); "
          "print(json.dumps({'rank': e.task.rank, 'targets': e.targets, 'obs': o.tolist()}))")


def test_reset_is_reproducible_in_a_new_process():
    env = KitchenOrderEnv(5, 1, 4)
    obs, _ = env.reset(seed=11)
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True, cwd=ROOT)
    other = json.loads(out.stdout)
    assert tuple(other["rank"]) == env.task.rank and tuple(other["targets"]) == env.targets
    assert np.array_equal(np.asarray(other["obs"], dtype=np.float32), obs)


def test_targets_vary_per_episode_and_are_observed():
    env = KitchenOrderEnv(4, 0, 0)
    view = TaskView(env)
    draws = set()
    for seed in range(8):
        obs, _ = env.reset(seed=seed)
        draws.add(env.targets)
        assert view.regions(obs).tolist() == list(env.targets)
        assert env.assignment == [REGIONS[t] for t in env.targets]
    assert len(draws) > 1


def test_the_blocker_starts_in_the_doorway():
    env = KitchenOrderEnv(4, 1, 2)
    obs, _ = env.reset(seed=0)
    b = env.task.blocker
    assert np.allclose(env.block_poses()[b, :2], env.cell_center(BLOCKER_CELL), atol=0.051)
    assert not env.doorway_clear()
    others = [i for i in range(4) if i != b]
    cells = [(KITCHEN.height - 1 - math.floor(y), math.floor(x)) for x, y, _ in env.block_poses()[others]]
    assert not set(cells) & set(DOORWAY)
    env0 = KitchenOrderEnv(4, 0, 2)
    env0.reset(seed=0)
    assert env0.task.blocker is None and env0.doorway_clear()


def test_is_success_is_in_every_info_and_true_only_when_all_are_put_away_by_the_rules():
    env = KitchenOrderEnv(3, 0, 0)
    sink, shelf = KITCHEN.named["s"][0], KITCHEN.named["h"][0]
    _, info = env.reset(seed=0, options={"targets": ["sink", "shelf", "bin"], "blocks": [sink, shelf, (5, 2)]})
    assert info["is_success"] is False
    assert [b.shape.sensor for b in env.blocks] == [True, True, False]   # put away at reset: stacked
    _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
    assert info["is_success"] is False and not terminated and not truncated
    short = KitchenOrderEnv(3, 0, 0, max_episode_steps=2)
    short.reset(seed=0)
    for _ in range(2):
        _, _, terminated, truncated, info = short.step(np.zeros(3, np.float32))
    assert truncated and not terminated and info["is_success"] is False


def test_dense_reward_shapes_and_bad_reward_is_refused():
    env = KitchenOrderEnv(3, 0, 0, reward="dense")
    env.reset(seed=0)
    assert env.step(np.array([1.0, 0.0, 0.0], np.float32))[1] != 0.0
    with pytest.raises(ValueError, match="reward"):
        KitchenOrderEnv(3, 0, 0, reward="shaped")


def test_target_draws_is_the_distribution_of_draw_targets():
    for n in (3, 4, 6):
        draws = target_draws(n)
        assert sum(draws.values()) == pytest.approx(1.0)
        assert all(np.bincount(t, minlength=3).max() <= 2 for t in draws)
    assert len(target_draws(6)) == 90 and all(p == pytest.approx(1 / 90) for p in target_draws(6).values())
    distinct = sum(p for t, p in target_draws(3).items() if len(set(t)) == 3)
    assert distinct == pytest.approx(6 * 4 * 2 / (6 * 5 * 4))
    rng = np.random.default_rng(0)
    counts: dict = {}
    for _ in range(4000):
        t = draw_targets(3, rng)
        counts[t] = counts.get(t, 0) + 1
    for t, p in target_draws(3).items():
        assert abs(counts.get(t, 0) / 4000 - p) < 4 * np.sqrt(p * (1 - p) / 4000)


def test_hand_made_state_placed_and_doorway():
    env = KitchenOrderEnv(3, 1, 0)
    sink = KITCHEN.named["s"][0]
    env.reset(seed=0, options={"targets": ["sink", "shelf", "bin"], "blocks": [sink, (3, 10), (5, 2)]})
    assert env.placed().tolist() == [True, False, False]
    assert not env.doorway_clear()                             # dish 1 stands in the doorway
    env.reset(seed=0, options={"targets": ["sink", "shelf", "bin"], "blocks": [sink, (5, 5), (5, 2)]})
    assert env.doorway_clear()


# ------------------------------------------------------------------ the rules in the world, through the options
@pytest.fixture(scope="module")
def skills():
    return load_skills("grip", order_world(3, 2))


def _episode(skills, n, d, task_seed, rank, seed):
    env, _ = order_high_level_env(skills, n, d, task_seed)
    stats = run_decisions(env, rank_policy(env, rank), seed=seed)
    return stats, env


def test_the_rank_order_clears_and_a_wrong_order_breaks_the_stack(skills):
    task = make_task(3, 2, 0)
    stats, env = _episode(skills, 3, 2, 0, task.rank, seed=1)
    assert stats["return"] > 0 and env.transition.terminated and stats["success"]
    world = env.env.unwrapped
    assert all(b.shape.sensor for b in world.blocks)           # every dish put away: stacked, collides with nothing
    wrong = tuple(2 - r for r in task.rank)                     # smallest first
    stats, env = _episode(skills, 3, 2, 0, wrong, seed=1)
    assert stats["return"] == 0 and env.transition.terminated and not stats["truncated"]
    assert not stats["success"]                                # a broken rule ends the episode, not a success
    assert env.env.unwrapped.placed().sum() == 1               # the first dish put away broke the rule


def test_a_dish_on_the_shelf_before_the_blocker_moves_hits_it(skills):
    b = make_task(3, 1, 0).blocker
    shelf_dish = (b + 1) % 3
    targets = ["bin"] * 3
    targets[shelf_dish], targets[(b + 2) % 3] = "shelf", "sink"
    high, _ = order_high_level_env(skills, 3, 1, 0)
    rank = [2, 2, 2]
    rank[shelf_dish], rank[b] = 0, 1                            # the shelf dish first
    choose = rank_policy(high, tuple(rank))
    world = high.env.unwrapped
    cells = {b: BLOCKER_CELL, shelf_dish: (5, 2), (b + 2) % 3: (7, 5)}
    obs, info = high.reset(seed=3, options={"targets": targets, "blocks": [cells[i] for i in range(3)]})
    mask = info["action_mask"]
    while True:
        obs, r, terminated, truncated, info = high.step(choose(obs, mask))
        mask = info["action_mask"]
        if terminated or truncated:
            break
    assert terminated and r == 0 and info["world_info"]["violation"] == "blocked"
    assert info["world_info"]["dish"] == shelf_dish and not world.doorway_clear()


def test_masks_allow_exactly_the_options_that_can_start(skills):
    env, _ = order_high_level_env(skills, 3, 1, 5)
    world = env.env.unwrapped
    names = env.option_names
    rng = np.random.default_rng(0)
    checked = 0
    for seed in range(3):
        _, info = env.reset(seed=seed)
        mask = info["action_mask"]
        while True:
            held, placed = world.held, world.blocks_in_target()
            for i in range(3):
                free_undone = held is None and not placed[i]
                assert mask[names.index(f"carry block {i}")] == (held == i and not placed[i])
                assert mask[names.index(f"place block {i}")] == (held == i and bool(placed[i]))
                assert mask[names.index(f"approach block {i}")] + mask[names.index(f"grasp block {i}")] == free_undone
            a = int(rng.choice(np.flatnonzero(mask)))
            _, _, terminated, truncated, info = env.step(a)
            if names[a].startswith("grasp"):
                assert world.held == int(names[a].split()[-1])   # an allowed grasp takes its dish
            checked += 1
            mask = info["action_mask"]
            if terminated or truncated:
                break
    assert checked > 10


# ------------------------------------------------------------------ arguments and the gymnasium contract
@pytest.mark.parametrize("kwargs, name", [
    ({"n_dishes": 2}, "n_dishes"), ({"n_dishes": 7}, "n_dishes"), ({"n_dishes": 3.0}, "n_dishes"),
    ({"n_dishes": True}, "n_dishes"), ({"difficulty": 3}, "difficulty"), ({"difficulty": -1}, "difficulty"),
    ({"task_seed": -1}, "task_seed"), ({"task_seed": "a"}, "task_seed"), ({"gripper": "yes"}, "gripper"),
    ({"max_episode_steps": 0}, "max_episode_steps"),
])
def test_bad_arguments_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        KitchenOrderEnv(**kwargs)


@pytest.mark.parametrize("options, match", [
    ({"colour": 1}, "unknown reset option"), ({"targets": ["sink"]}, "targets"),
    ({"targets": ["sink", "oven", "bin"]}, "oven"), ({"start": "S"}, "start"),
    ({"blocks": [(5, 2), (5, 2), (7, 5)]}, "distinct"),
])
def test_bad_reset_options_name_the_option(options, match):
    with pytest.raises(ValueError, match=match):
        KitchenOrderEnv(3, 0).reset(seed=0, options=options)


def test_hard_tasks_are_made_by_the_registered_id_and_random_orders_rarely_clear_them():
    for n, d, s in HARD_TASKS:
        env = gym.make("worlds/KitchenOrder-v0", n_dishes=n, difficulty=d, task_seed=s)
        assert env.unwrapped.task == make_task(n, d, s) and env.unwrapped.max_episode_steps == 150 * n
    assert np.mean([order_probability(n, d) for n, d, _ in HARD_TASKS]) == pytest.approx(0.0614, abs=1e-4)


def test_check_env_and_registration():
    env = gym.make("worlds/KitchenOrder-v0", n_dishes=3, difficulty=1, render_mode="rgb_array")
    assert isinstance(env.unwrapped, KitchenOrderEnv) and env.unwrapped.max_episode_steps == 450
    check_env(env.unwrapped, skip_render_check=False)


def _obs(view, agent, blocks, held=0.0):
    """A hand-made observation: agent ``(x, y)``, held flag, dish centres (angle 0), targets sink, shelf, bin."""
    targets = view.region_centres[[SINK, SHELF, BIN]].reshape(-1)
    dishes = np.concatenate([[x, y, 1.0, 0.0] for x, y in blocks])
    return np.concatenate([[*agent, 0.0, 0.0, held], dishes, targets]).astype(np.float32)


def test_placed_status_on_hand_made_observations():
    from skillworks.tasks.kitchen.order import OrderStatus, PlacedStatus

    view = TaskView(order_world(3, 0))
    status = PlacedStatus(view)
    assert status.n_states == 7 * 8
    sink = view.region_centres[SINK]
    far = [(5.5, 4.5), (3.5, 2.5)]
    assert status(_obs(view, (6.5, 3.5), [sink, *far])) == 1                   # dish 0 placed, hands free
    touching = (6.5 + 0.25 + 0.3 + 0.01, 3.5)
    assert status(_obs(view, (6.5, 3.5), [sink, touching, far[1]])) == 2 * 8 + 1  # dish 1 graspable
    assert status(_obs(view, (6.5, 3.5), [sink, touching, far[1]], held=3.0)) == (1 + 3 + 2) * 8 + 1
    with pytest.raises(ValueError, match="status"):
        order_high_level_env(load_skills("grip", order_world(3, 0)), 3, 0, status="nearest")
    assert PlacedStatus(view)(_obs(view, (6.5, 3.5), [sink, *far])) == OrderStatus(view).decode(
        OrderStatus(view)(_obs(view, (6.5, 3.5), [sink, *far])))[1] @ [1, 2, 4]
