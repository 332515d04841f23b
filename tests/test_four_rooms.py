"""Continuous four rooms: gymnasium contract, cell helpers, containment invariant, determinism."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from worlds import physics
from worlds.four_rooms import FourRoomsEnv
from worlds.layout import Layout, LayoutError
from worlds.layouts import FOUR_ROOMS, G1


def held_max_commands(rng: np.random.Generator, n: int, max_hold: int = 10) -> np.ndarray:
    """``n`` actions on the boundary of the action box (maximum command), each held 1..max_hold steps."""
    out = np.empty((n, 2))
    i = 0
    while i < n:
        theta = rng.uniform(0, 2 * math.pi)
        a = np.array([math.cos(theta), math.sin(theta)])
        a = np.clip(a / np.abs(a).max(), -1, 1)
        k = int(rng.integers(1, max_hold + 1))
        out[i : i + k] = a
        i += k
    return out


def run_and_collect(env: FourRoomsEnv, actions: np.ndarray) -> np.ndarray:
    pos = np.empty((len(actions), 2))
    for i, a in enumerate(actions):
        obs, _, terminated, truncated, _ = env.step(a)
        pos[i] = env.agent.body.position
        if terminated or truncated:
            env.reset()
    return pos


# ------------------------------------------------------------------ gymnasium contract
@pytest.mark.parametrize("action_type", ["velocity", "force"])
def test_check_env(action_type):
    env = gym.make("worlds/FourRooms-v0", action_type=action_type, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)


def test_make_and_spaces():
    env = gym.make("worlds/FourRooms-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=3)
    assert obs.shape == (6,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    assert info["cell"] in FOUR_ROOMS.index
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    env.close()


def test_same_seed_same_trajectory():
    actions = held_max_commands(np.random.default_rng(1), 300)
    runs = []
    for _ in range(2):
        env = FourRoomsEnv()
        obs, _ = env.reset(seed=11)
        traj = [obs]
        for a in actions:
            traj.append(env.step(a)[0])
        runs.append(np.array(traj))
    # and the same env reset again with the same seed
    obs, _ = env.reset(seed=11)
    traj = [obs] + [env.step(a)[0] for a in actions]
    assert np.array_equal(runs[0], runs[1])
    assert np.array_equal(runs[0], np.array(traj))
    other, _ = FourRoomsEnv().reset(seed=12)
    assert not np.array_equal(other, runs[0][0])


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    kwargs = {"context": "spawn"} if mode == "async" else {}
    envs = gym.make_vec("worlds:worlds/FourRooms-v0", num_envs=2, vectorization_mode=mode, vector_kwargs=kwargs)
    try:
        obs, _ = envs.reset(seed=0)
        assert obs.shape == (2, 6)
        obs2, reward, terminated, truncated, _ = envs.step(np.full((2, 2), 0.5, dtype=np.float32))
        assert obs2.shape == (2, 6) and reward.shape == (2,)
        assert np.all(obs2[:, 0] > obs[:, 0])  # moved right
    finally:
        envs.close()


# ------------------------------------------------------------------ cells <-> positions
def test_cell_helpers_round_trip_and_orientation():
    env = FourRoomsEnv()
    H = FOUR_ROOMS.height
    for cell in FOUR_ROOMS.cells:
        x, y = env.cell_center(cell)
        assert (x, y) == (cell[1] + 0.5, H - cell[0] - 0.5)
        assert env.cell_of((x, y)) == cell
        for dx, dy in ((-0.49, -0.49), (0.49, 0.49), (0.49, -0.49)):
            assert env.cell_of((x + dx, y + dy)) == cell
        assert env.room_of((x, y)) == FOUR_ROOMS.room_of(cell)
        assert env.hallway_of((x, y)) == (cell if cell in FOUR_ROOMS.hallways else None)
    # y is up: the row above has the larger y
    assert env.cell_center((1, 1))[1] > env.cell_center((2, 1))[1]
    assert env.hallway_of(env.cell_center(G1)) == G1 and env.room_of(env.cell_center(G1)) is None
    cells = physics.cells_of(FOUR_ROOMS, np.array([env.cell_center(c) for c in FOUR_ROOMS.cells]))
    assert [tuple(c) for c in cells.tolist()] == list(FOUR_ROOMS.cells)


def test_wall_rects_cover_exactly_the_walls():
    rects = physics.wall_rects(FOUR_ROOMS, frame=False)
    H = FOUR_ROOMS.height
    covered = set()
    for x0, y0, x1, y1 in rects:
        for col in range(int(x0), int(x1)):
            for y in range(int(y0), int(y1)):
                cell = (H - 1 - y, col)
                assert cell not in covered
                covered.add(cell)
    assert covered == set(FOUR_ROOMS.walls)


# ------------------------------------------------------------------ dynamics, reward, episode end
def test_velocity_command_is_tracked_and_capped():
    env = FourRoomsEnv(start=(3, 2))
    env.reset(seed=0)
    for _ in range(3):
        obs = env.step(np.array([1.0, 0.0]))[0]
    assert obs[2] == pytest.approx(2.0, abs=1e-4) and abs(obs[3]) < 1e-6
    for _ in range(3):
        obs = env.step(np.array([1.0, 1.0]))[0]  # corner command -> unit norm -> speed max_speed
    assert math.hypot(obs[2], obs[3]) == pytest.approx(2.0, abs=1e-4)
    assert obs[2] == pytest.approx(obs[3], abs=1e-4)


def test_force_drive_accelerates_and_friction_stops():
    env = FourRoomsEnv(action_type="force", start=(3, 3))
    env.reset(seed=0)
    obs = env.step(np.array([1.0, 0.0]))[0]
    # F = 10, friction 2, m = 1: a = 8 over 0.1 s (capped at 2 units/s)
    assert obs[2] == pytest.approx(0.8, abs=1e-3)
    for _ in range(20):
        obs = env.step(np.zeros(2))[0]
    assert np.allclose(obs[2:4], 0.0, atol=1e-9)


def test_goal_terminates_with_reward_one():
    env = FourRoomsEnv(start=(6, 9))  # the cell above the hallway G1 = (7, 9)
    env.reset(seed=0)
    rewards = []
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0, -1.0]))
        rewards.append(reward)
        if terminated:
            break
    assert terminated and not truncated and info["is_success"]
    assert rewards[-1] == 1.0 and sum(rewards[:-1]) == 0.0
    assert env.cell_of(obs[:2]) == G1


def test_time_limit_truncates():
    env = FourRoomsEnv(max_episode_steps=5, start=(1, 1))
    env.reset(seed=0)
    for t in range(5):
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
        assert not terminated and truncated == (t == 4)


def test_dense_reward_is_a_telescoping_potential():
    env = FourRoomsEnv(reward="dense", start=(1, 1), goal=G1, max_episode_steps=10_000)
    env.reset(seed=0)
    d0 = env._dist[env.cell_of(env.agent_position)]
    total = 0.0
    for a in held_max_commands(np.random.default_rng(5), 400):
        _, r, terminated, truncated, _ = env.step(a)
        total += r
        assert not terminated
    d1 = env._dist[env.cell_of(env.agent_position)]
    assert total == pytest.approx(0.1 * (d0 - d1))


def test_reset_options_override_start_and_goal():
    env = FourRoomsEnv()
    obs, info = env.reset(seed=0, options={"start": (9, 2), "goal": (2, 2)})
    assert info["cell"] == (9, 2) and tuple(obs[4:]) == env.cell_center((2, 2))
    obs, info = env.reset(seed=0)
    assert tuple(obs[4:]) == env.cell_center(G1)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"begin": (1, 1)})


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("action", "message"),
    [
        ([np.nan, 0.0], r"action\[0\] = nan is NaN"),
        ([0.0, np.inf], r"action\[1\] = inf is infinite"),
        ([1.5, 0.0], r"action\[0\] = 1.5 is outside \[-1, 1\]"),
        ([0.0, 0.0, 0.0], r"shape \(2,\), got shape \(3,\)"),
        ([[0.0, 0.0]], r"shape \(2,\), got shape \(1, 2\)"),
        ("up", r"numeric array"),
    ],
)
def test_bad_actions_raise(action, message):
    env = FourRoomsEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="action_type"):
        FourRoomsEnv(action_type="torque")
    with pytest.raises(ValueError, match="reward"):
        FourRoomsEnv(reward="shaped")
    with pytest.raises(ValueError, match="radius"):
        FourRoomsEnv(radius=0.6)
    with pytest.raises(physics.PhysicsError, match="max_speed"):
        FourRoomsEnv(max_speed=50.0, substeps=1)
    with pytest.raises(ValueError, match="substeps"):
        FourRoomsEnv(substeps=0)
    with pytest.raises(LayoutError, match="wall"):
        FourRoomsEnv(goal=(0, 0))
    with pytest.raises(ValueError, match="goal is required"):
        FourRoomsEnv(layout=Layout.from_string("#####\n#...#\n#####"))
    with pytest.raises(TypeError, match="Layout"):
        FourRoomsEnv(layout="#####")


# ------------------------------------------------------------------ containment invariant
@pytest.mark.slow
@pytest.mark.parametrize("action_type", ["velocity", "force"])
def test_containment_1e5_steps_at_max_command(action_type):
    env = FourRoomsEnv(action_type=action_type, goal=(11, 11), max_episode_steps=2000)
    env.reset(seed=0)
    pos = run_and_collect(env, held_max_commands(np.random.default_rng(0), 100_000))
    depth = physics.disk_rect_penetration(pos, env.radius, env.wall_rects)
    assert depth.max() <= physics.penetration_tolerance(env.max_speed, env.dt / env.substeps)
    cells = physics.cells_of(FOUR_ROOMS, pos)
    free = physics.free_mask(FOUR_ROOMS)
    assert free[cells[:, 0], cells[:, 1]].all()


@st.composite
def small_layouts(draw):
    h, w = draw(st.integers(4, 7)), draw(st.integers(4, 7))
    walls = draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w))
    rows = ["".join("#" if walls[r * w + c] and r % 2 == 0 else "." for c in range(w)) for r in range(h)]
    rows[0] = ".." + rows[0][2:]  # the goal (0, 0) and a start cell next to it are free
    return Layout.from_string("\n".join(rows))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    layout=small_layouts(),
    commands=st.lists(st.tuples(st.floats(0, 2 * math.pi), st.integers(1, 15)), min_size=1, max_size=12),
    seed=st.integers(0, 2**16),
)
def test_containment_random_layouts(layout, commands, seed):
    env = FourRoomsEnv(layout=layout, goal=(0, 0), max_episode_steps=10_000)
    env.reset(seed=seed)
    actions = []
    for theta, hold in commands:
        a = np.array([math.cos(theta), math.sin(theta)])
        actions += [a / np.abs(a).max()] * hold
    pos = run_and_collect(env, np.array(actions))
    depth = physics.disk_rect_penetration(pos, env.radius, env.wall_rects)
    assert depth.max() <= physics.penetration_tolerance(env.max_speed, env.dt / env.substeps)


def test_penetration_measure_is_right():
    rects = [(0.0, 0.0, 1.0, 1.0)]
    d = physics.disk_rect_penetration(np.array([[1.2, 0.5], [1.3, 0.5], [0.9, 0.5], [2.0, 2.0]]), 0.25, rects)
    assert np.allclose(d, [0.05, -0.05, 0.35, 0.25 - math.hypot(1, 1)])


# ------------------------------------------------------------------ the two velocity-update paths
@pytest.mark.parametrize("action_type", ["velocity", "force"])
def test_fast_and_public_pymunk_paths_agree_bitwise(monkeypatch, action_type):
    assert physics.FAST  # the pinned pymunk exposes its cffi bindings: the fast path is the one in use
    actions = held_max_commands(np.random.default_rng(7), 300)

    def trajectory():
        env = FourRoomsEnv(action_type=action_type, goal=(11, 11))
        return np.array([env.reset(seed=3)[0]] + [env.step(a)[0] for a in actions])

    fast = trajectory()
    monkeypatch.setattr(physics, "FAST", False)
    public = trajectory()
    assert np.array_equal(fast, public)


def test_speed_cap_bites_in_both_paths(monkeypatch):
    for fast in (True, False):
        space = physics.make_space()
        agent = physics.Agent(space, (0.0, 0.0), 0.25, 1.0, 2.0, 0.01, fast=fast)
        agent.body.velocity = (30.0, 40.0)  # 50 units/s, 25x the cap
        space.step(0.01)
        x, y, vx, vy = agent.state()
        # capped to 2 along (0.6, 0.8), then the joint pulls towards the resting control body by ≤ 20·0.01
        assert math.hypot(vx, vy) == pytest.approx(1.8)
        assert (vx, vy) == pytest.approx((1.08, 1.44))
        assert (x, y) == pytest.approx((0.3, 0.4))  # a substep moves first, with the velocity it was given
        space.step(0.01)
        assert agent.state()[:2] == pytest.approx((0.3 + 1.08 * 0.01, 0.4 + 1.44 * 0.01))


def test_agent_never_falls_asleep():
    space = physics.make_space(sleep_time=0.05)
    agent = physics.Agent(space, (0.0, 0.0), 0.25, 1.0, 2.0, 0.01)
    for _ in range(100):  # 1 s at rest: 20x the sleep time
        space.step(0.01)
    assert not agent.body.is_sleeping
    agent.command_velocity(1.0, 0.0)
    for _ in range(50):
        space.step(0.01)
    assert agent.state()[2] == pytest.approx(1.0)


def test_step_is_one_command_then_pure_space_steps():
    """The env's step = set the control once, then ``substeps`` bare ``space.step`` calls (what the benchmark replays)."""
    actions = held_max_commands(np.random.default_rng(2), 200) * 0.7  # inside the unit disk: no rescaling
    env = FourRoomsEnv(goal=(11, 11))
    env.reset(seed=4)
    ours = np.array([env.step(a)[0][:4] for a in actions], dtype=np.float64)
    env.reset(seed=4)
    bare = []
    for ax, ay in actions.tolist():
        env.agent.control.velocity = (ax * env.max_speed, ay * env.max_speed)
        for _ in range(env.substeps):
            env.space.step(env.dt / env.substeps)
        bare.append(env.agent.state())
    assert np.array_equal(ours, np.array(bare, dtype=np.float32))


def test_a_copied_space_keeps_the_speed_cap():
    env = FourRoomsEnv(start=(3, 3))
    env.reset(seed=0)
    copy = env.space.copy()
    disk = next(b for b in copy.bodies if b.body_type == b.DYNAMIC)
    disk.velocity = (30.0, 40.0)
    copy.step(0.01)
    assert tuple(disk.velocity) == pytest.approx((1.08, 1.44))


def test_reset_to_a_continuous_state():
    env = FourRoomsEnv()
    obs, info = env.reset(seed=0, options={"position": (2.3, 10.6), "velocity": (1.0, -0.5)})
    assert np.allclose(obs[:4], [2.3, 10.6, 1.0, -0.5], atol=1e-6) and info["cell"] == (2, 2)
    obs = env.step(np.array([0.5, -0.25]))[0]  # the same velocity commanded: it keeps moving at it
    assert np.allclose(obs[2:4], [1.0, -0.5], atol=1e-6)
    with pytest.raises(ValueError, match="into a wall"):
        env.reset(options={"position": (1.1, 10.5)})  # 0.15 from the outer wall, radius 0.25
    with pytest.raises(ValueError, match="speed ≤ max_speed"):
        env.reset(options={"position": (2.5, 10.5), "velocity": (3.0, 0.0)})
