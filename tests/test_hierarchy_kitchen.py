"""Kitchen options: initiation sets refuse, terminations fire at subgoals, shipped skills reach them, options call options."""

from __future__ import annotations

import json

import numpy as np
import pytest

from options.core import checkpoint
from options.execution import run_option
from skillworks.tasks.kitchen.options import (TIME_LIMITS, BlockStatus, HeldBlock, KitchenView, clear_counter,
                                              kitchen_options, kitchen_world)
from options.option import InitiationError
from skillworks.tasks.kitchen.routing import Router
from skillworks.tasks.kitchen.skills import SKILL_SETS, Approach, Carry, load_skill, load_skills, make_skill
from skillworks.tasks.kitchen.experiment import evaluate_skill, main
from worlds.kitchen import KITCHEN, KitchenEnv

SINK, SHELF, BIN = (1, 1), (1, 10), (8, 1)  # one cell inside each default target region


@pytest.fixture(scope="module")
def kit():
    env = kitchen_world("grip")
    skills = load_skills("grip", env)
    view = KitchenView(env)
    opts = kitchen_options(env, skills, view)
    return env, skills, view, {o.name: o for o in opts}


def test_options_refuse_to_start_outside_their_initiation_sets(kit):
    env, _, view, opts = kit
    obs, _ = env.reset(seed=3)
    assert view.held(obs) is None and view.graspable(obs) is None
    for name in ("grasp block 0", "carry block 1", "place block 2"):
        with pytest.raises(InitiationError, match=name):
            run_option(env, obs, opts[name], 0.99, np.random.default_rng(0))
    # block 0 already in its target (the sink): approaching it is refused
    obs, _ = env.reset(seed=0, options={"blocks": [SINK, (6, 9), (3, 5)]})
    assert view.done(obs).tolist() == [True, False, False]
    with pytest.raises(InitiationError, match="approach block 0"):
        run_option(env, obs, opts["approach block 0"], 0.99, np.random.default_rng(0))
    assert opts["approach block 1"].initiation(obs)


def test_terminations_fire_at_their_subgoals(kit):
    env, _, view, opts = kit
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=11)
    trail = []
    for kind in SKILL_SETS["grip"]:
        o = opts[f"{kind} block 1"]
        res = run_option(env, obs, o, 0.99, rng)
        obs = res.next_obs
        trail.append((kind, res.transition.k))
        assert not res.transition.truncated
        if kind == "approach":
            assert view.graspable(obs) == 1 and o.termination(obs) == 1.0 and res.transition.k < TIME_LIMITS[kind]
        elif kind == "grasp":
            assert view.held(obs) == 1 and env.unwrapped.held == 1
        elif kind == "carry":
            assert view.done(obs)[1] and o.termination(obs) == 1.0 and res.transition.k < TIME_LIMITS[kind]
        else:
            assert view.held(obs) is None and env.unwrapped.blocks_in_target()[1]
    assert [k for k, _ in trail] == ["approach", "grasp", "carry", "place"]


@pytest.mark.parametrize("mode, kind, rate", [("grip", "approach", 0.9), ("grip", "carry", 0.9),
                                              ("push", "approach", 0.75), ("push", "push", 0.75)])
def test_shipped_skills_reach_their_subgoal_from_held_out_starts(mode, kind, rate):
    """Measured on 200 other held-out starts: grip approach 1.00, carry 1.00; push approach 0.955, push 0.984."""
    env = kitchen_world(mode)
    skills = load_skills(mode, env)
    r = evaluate_skill(mode, kind, skills[kind], env, range(9_000_000, 9_000_012), skills, np.random.default_rng(1))
    assert r["starts"] >= 10
    assert r["success"] >= rate, r


def test_skill_save_load_round_trip_gives_identical_actions(kit, tmp_path):
    env, skills, _, _ = kit
    obs = [env.reset(seed=s)[0] for s in range(5)]
    for kind in ("approach", "carry"):
        s = skills[kind].for_block(2)
        path = s.save(tmp_path / f"{kind}.npz")
        back = load_skill(path)
        assert type(back) is type(s) and back.block == 2
        np.testing.assert_array_equal(back.get_params(), s.get_params())
        for o in obs:
            np.testing.assert_array_equal(back.act(o), s.act(o))
    with pytest.raises(checkpoint.CheckpointError, match="not a kitchen skill"):
        checkpoint.save(tmp_path / "other.npz", "skill.other", 1, {}, {"params": np.zeros(2)})
        load_skill(tmp_path / "other.npz")


def test_clear_the_counter_calls_the_block_options_and_clears(kit):
    env, _, view, opts = kit
    cc = clear_counter(view, list(opts.values()))
    obs, _ = env.reset(seed=5)
    res = run_option(env, obs, cc, 0.99, np.random.default_rng(0))
    assert res.transition.terminated and env.unwrapped.blocks_in_target().all() and env.unwrapped.held is None
    assert res.transition.k == len(res.trace) and res.transition.reward == pytest.approx(0.99 ** (res.transition.k - 1))
    obs, _ = env.reset(seed=0, options={"blocks": [SINK, SHELF, BIN]})
    with pytest.raises(InitiationError, match="clear the counter"):
        run_option(env, obs, cc, 0.99, np.random.default_rng(0))


def test_view_and_abstraction_agree_with_the_world(kit):
    env, _, view, _ = kit
    world = env.unwrapped
    rng = np.random.default_rng(0)
    for s in range(20):
        obs, _ = env.reset(seed=s)
        for _ in range(30):
            obs, *_ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        np.testing.assert_array_equal(view.done(obs), world.blocks_in_target())
        assert view.held(obs) == world.held
    for _ in range(5):
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(np.array([0.0, 0.0, 1.0], np.float32))  # grasp whatever touches: held index in bounds
    status = BlockStatus(view)
    assert status.n_states == 9 * 8
    obs, _ = env.reset(seed=0, options={"blocks": [SINK, (6, 9), BIN]})
    assert status(obs) == 1 * 8 + 0b101  # blocks 0 and 2 done; hands free, block 1 the nearest undone
    obs, _ = env.reset(seed=0, options={"blocks": [(6, 5), (2, 2), (3, 8)], "start": (6, 6)})
    assert status(obs) == 0  # nothing done; hands free, block 0 the nearest


def test_router_goes_around_the_island():
    router = Router(KITCHEN)
    below, above = np.array([6.0, 3.5]), np.array([6.0, 7.5])  # the island fills x ∈ [4, 8], y ∈ [5, 6]
    assert not router.visible(below, above, 0.3)[0]
    assert router.clearance(np.array([1.5, 1.5])) == pytest.approx(0.5, abs=router.resolution)
    aim, left = router.waypoint(below, above, 0.3)
    assert router.visible(below, aim, 0.3)[0] and not np.allclose(aim, above)
    assert left > np.linalg.norm(above - below) + 1.0  # the way round is longer than the straight line
    pts = router.path(below, above)
    assert all(KITCHEN.is_free((KITCHEN.height - 1 - int(np.floor(y)), int(np.floor(x)))) for x, y in pts)


def test_bad_input_is_named():
    env = kitchen_world("grip")
    with pytest.raises(ValueError, match="unknown mode"):
        make_skill("fly", "approach", env)
    with pytest.raises(ValueError, match="no skill 'push'"):
        make_skill("grip", "push", env)
    with pytest.raises(ValueError, match="KitchenSkill: block = 3 and n_blocks = 3: must be block < n_blocks"):
        Approach(3, 3, True, str(KITCHEN))
    with pytest.raises(ValueError, match="gripper=True"):
        HeldBlock(KitchenEnv(gripper=False))
    with pytest.raises(ValueError, match="Carry has 2 parameters"):
        Carry(0, 3, True, str(KITCHEN), params=[1.0])


def test_experiment_writes_its_run_folder(tmp_path):
    out = tmp_path / "run"
    assert main(["--seeds", "1", "--episodes", "4", "--eval-every", "2", "--eval-episodes", "2",
                 "--heldout-starts", "3", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for name in ("config.json", "metrics.csv", "eval.csv", "skills.csv", "summary.md", "summary.json",
                 "plots/learning.png"):
        assert (out / name).exists(), name
    assert len(summary["cleared_final"]) == 1 and summary["budget_steps"][0] > summary["skill_steps"]
    assert 0 <= summary["clear_counter"]["cleared"] <= 1
    if summary["gif"] is not None:
        assert (out / "cleared.gif").stat().st_size > 0


@pytest.mark.parametrize("learner", ["smdp_q", "pg"])
def test_high_level_learners_run_over_the_options(kit, learner):
    from skillworks.tasks.kitchen.experiment import KitchenConfig, learn_high_level

    _, skills, _, _ = kit
    cfg = KitchenConfig(learner=learner, episodes=3, eval_every=3, eval_episodes=2, seeds=1)
    res = learn_high_level(cfg, skills, seed=0)
    assert [e["episode"] for e in res["evals"]] == [0, 3]
    assert len(res["episodes"]) == 3 and res["learn_steps"] == sum(r["steps"] for r in res["episodes"])
    assert all(0 <= e["cleared"] <= 1 for e in res["evals"])
    with pytest.raises(ValueError, match="KitchenConfig: learner = 'dqn': must be one of 'pg', 'smdp_q'"):
        KitchenConfig(learner="dqn")


def test_kitchen_options_env_passes_check_env_and_maskable_ppo_runs_on_it(kit):
    from gymnasium.utils.env_checker import check_env
    from sb3_contrib import MaskablePPO

    from skillworks.tasks.kitchen.options import high_level_env

    _, skills, _, _ = kit
    env, status = high_level_env("grip", skills, max_episode_steps=120)
    check_env(env, skip_render_check=True)
    assert env.observation_space.n == status.n_states
    model = MaskablePPO("MlpPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=16)
    obs, info = env.reset(seed=1)
    action, _ = model.predict(obs, action_masks=info["action_mask"], deterministic=True)
    assert info["action_mask"][int(action)]


def test_view_reads_the_world_through_its_public_accessors():
    world = kitchen_world("grip")
    base = world.unwrapped
    view = KitchenView(world)
    masks = base.block_target_masks()
    assert masks.shape == (base.n_blocks, base.layout.height, base.layout.width)
    for i, name in enumerate(base.assignment):
        assert {tuple(c) for c in np.argwhere(masks[i])} == set(base.target_cells[name])
    for seed in range(5):
        obs, _ = world.reset(seed=seed, options={"blocks": [SINK, SHELF, (6, 9)]} if seed == 0 else None)
        assert view.done(obs).tolist() == base.blocks_in_target().tolist()
    cells = base.spawn_cells
    cells.clear()                                          # a copy: the world's own list is untouched
    assert base.spawn_cells and not set(base.spawn_cells) & {c for v in base.target_cells.values() for c in v}
