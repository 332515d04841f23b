"""The MiniGrid room against the env's own truth: terminations, initiation sets, success, contracts."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from minigrid.core.constants import DIR_TO_VEC
from options.execution import run_option
from skillworks.tasks.minigrid import state
from skillworks.tasks.minigrid.agent import AgentConfig, options_env, train_agent
from skillworks.tasks.minigrid.options import OPTION_NAMES
from skillworks.tasks.minigrid.skills import NavigationConfig, NavigationSkill
from skillworks.tasks.minigrid.world import make_world, task


def _env(key="doorkey_8x8", seed=3):
    env = options_env(key, NavigationSkill(NavigationConfig(), 0))
    env.reset(seed=seed)
    return env


def _option(env, name):
    return env.options[OPTION_NAMES.index(name)]


def _face(env, target):
    """Put the agent on a free cell next to ``target`` facing it; return False if there is none."""
    u = env.env.unwrapped
    for d, (dx, dy) in enumerate(DIR_TO_VEC):
        stand = (target[0] - int(dx), target[1] - int(dy))
        if u.grid.get(*stand) is None and state.room_map(env.env, False).labels[stand] >= 0:
            u.agent_pos, u.agent_dir = np.array(stand), d
            env.world_obs = u.gen_obs()
            return True
    return False


def _only(env, kind):
    (pos, obj), = state.objects_of(env.env, kind)
    return pos, obj


def test_pick_up_key_terminates_exactly_when_the_key_is_carried():
    env = _env()
    key_pos, key = _only(env, "key")
    pick = _option(env, "pick up key")
    go = _option(env, "go to key")
    assert _face(env, key_pos)
    assert go.initiation(None) is False                   # already facing it: nothing to go to
    assert pick.initiation(None) is True
    pick.reset(None)
    assert pick.termination(None) == 0.0 and env.env.unwrapped.carrying is None
    run_option(env.env, env.world_obs, pick, 0.99, np.random.default_rng(0))
    assert env.env.unwrapped.carrying is key
    assert pick.termination(None) == 1.0
    assert pick.initiation(None) is False                 # hands full


def test_open_door_needs_the_key_and_terminates_when_the_door_is_open():
    env = _env()
    door_pos, door = _only(env, "door")
    key_pos, key = _only(env, "key")
    opener = _option(env, "open door")
    assert door.is_locked and _face(env, door_pos)
    assert opener.initiation(None) is False               # locked, no key
    assert _option(env, "go to closed door").initiation(None) is False
    u = env.env.unwrapped
    u.grid.set(*key_pos, None)
    u.carrying = key
    assert opener.initiation(None) is True
    opener.reset(None)
    assert opener.termination(None) == 0.0
    run_option(env.env, env.world_obs, opener, 0.99, np.random.default_rng(0))
    assert door.is_open and opener.termination(None) == 1.0
    through = _option(env, "pass door")
    assert through.initiation(None) is True
    through.reset(None)
    beyond = tuple(int(v) for v in np.asarray(door_pos) + DIR_TO_VEC[u.agent_dir])
    assert through.target == beyond and through.termination(None) == 0.0


def test_go_to_terminations_equal_the_state_predicates():
    env = _env()
    key_pos, _ = _only(env, "key")
    go = _option(env, "go to key")
    go.reset(None)
    assert go.target == key_pos
    u = env.env.unwrapped
    rm = state.room_map(env.env, False)
    for x in range(u.width):
        for y in range(u.height):
            if u.grid.get(x, y) is not None or rm.labels[x, y] < 0:
                continue
            for d in range(4):
                u.agent_pos, u.agent_dir = np.array((x, y)), d
                assert go.termination(None) == float(state.front(env.env) == key_pos)


def test_success_is_the_env_reward_on_reaching_the_goal():
    env = _env("fourrooms", seed=5)
    goal_pos, _ = _only(env, "goal")
    assert _face(env, goal_pos)
    go = _option(env, "go to goal")
    assert go.initiation(None)
    _, reward, terminated, truncated, info = env.execute(OPTION_NAMES.index("go to goal"))
    # the skill is untrained: it reaches the goal only if its first steps happen to; the env is the judge
    assert info["is_success"] == (terminated and info["primitive_return"] > 0)
    assert terminated == (tuple(int(v) for v in env.env.unwrapped.agent_pos) == goal_pos)
    assert go.termination(None) == float(terminated)


def test_initiation_masks_follow_the_state():
    env = _env()
    mask = env.action_masks()
    names = [n for n, m in zip(OPTION_NAMES, mask) if m]
    assert "go to key" in names and "open door" not in names and "pass door" not in names
    assert not any(n.startswith("go to opening") for n in names)      # a door, no openings
    fr = _env("fourrooms", seed=1)
    assert len(state.room_map(fr.env, True).openings) == 4
    assert state.room_map(fr.env, True).n_rooms == 4
    assert sum(fr.action_masks()[OPTION_NAMES.index("go to opening 0"):][:4]) == 2   # two openings per room


@pytest.mark.parametrize("key", ["doorkey_8x8", "fourrooms"])
def test_options_env_passes_the_gymnasium_checker(key):
    check_env(options_env(key, NavigationSkill(NavigationConfig(), 0)), skip_render_check=True)
    check_env(options_env(key, NavigationSkill(NavigationConfig(), 0), discrete=False), skip_render_check=True)


def test_a_seed_gives_the_same_numbers_and_training_learns():
    cfg = AgentConfig(task="doorkey_8x8", skill=NavigationConfig(frames=3000), high_frames=2000, check_every=1000,
                      check_episodes=3)
    a, b = train_agent(cfg, seed=1), train_agent(cfg, seed=1)
    assert a.checks == b.checks and a.frames == b.frames
    assert np.array_equal(a.agent.skill.learners["reach"].q, b.agent.skill.learners["reach"].q)
    assert a.agent.skill.frames == 3000 and np.abs(a.agent.skill.learners["reach"].q).sum() > 0


def test_bad_input_names_the_parameter():
    with pytest.raises(ValueError, match="task must be one of"):
        task("nope")
    with pytest.raises(ValueError, match="high_frames"):
        AgentConfig(high_frames=0)
    with pytest.raises(ValueError, match="clip"):
        NavigationConfig(clip=0)
    with pytest.raises(ValueError, match="mode"):
        NavigationSkill(NavigationConfig(), 0).act(make_world("doorkey_8x8"), (1, 1), "jump")


def test_quick_benchmark_prints_figure_lines(monkeypatch, capsys):
    from benchmarks import bench_minigrid as bench
    monkeypatch.setattr(bench, "BUDGETS", {k: bench.Budget(2000, 2000) for k in bench.BUDGETS})
    monkeypatch.setattr(bench, "ppo_success", lambda key, frames, seed, episodes: 0.0)
    bench.main(["--quick", "--tasks", "doorkey_8x8"])
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines() if x.startswith("{")]
    assert [x["figure"] for x in lines] == ["minigrid_doorkey_8x8_success", "minigrid_doorkey_8x8_frames"]
    for x in lines:
        assert {"figure", "value", "unit", "peer", "peer_value", "ratio", "iqm", "iqm_low", "iqm_high"} <= set(x)
    assert 0.0 <= lines[0]["value"] <= 1.0 and lines[0]["episodes"] == 20 and lines[0]["peer_episodes"] == 10
