"""worlds.grid: exact slip model, sampled dynamics against it, episode ends, errors, rendering, batching."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import stats

import worlds
from worlds import Layout, LayoutError
from worlds.grid import BatchedGridWorld, GridWorld, draw_grid
from worlds.layouts import FOUR_ROOMS, G1, G2, START

UP, DOWN, LEFT, RIGHT = range(4)
IDX = FOUR_ROOMS.index
SLIP = 1 / 3


def _p(env, cell, action):
    """Transition distribution from ``cell`` under ``action`` as {cell: prob}."""
    row = env.P[IDX[cell], action]
    return {FOUR_ROOMS.cells[j]: row[j] for j in np.flatnonzero(row)}


def _chi2_pvalue(counts: np.ndarray, P: np.ndarray) -> float:
    """Pooled chi-square p-value of transition counts ``[n, 4, n]`` against ``P`` (pairs with ≥ 50 visits)."""
    stat, dof = 0.0, 0
    for s in range(P.shape[0]):
        for a in range(P.shape[1]):
            n = counts[s, a].sum()
            support = P[s, a] > 0
            if n < 50 or support.sum() < 2:
                continue
            assert counts[s, a][~support].sum() == 0, f"impossible transition from {s} under {a}"
            expected = n * P[s, a][support]
            stat += ((counts[s, a][support] - expected) ** 2 / expected).sum()
            dof += support.sum() - 1
    assert dof > 100
    return float(stats.chi2.sf(stat, dof))


# ----------------------------------------------------------------------------- exact model
def test_model_shapes_and_rows_sum_to_one():
    env = GridWorld()
    n = 104
    assert env.observation_space == gym.spaces.Discrete(n) and env.action_space == gym.spaces.Discrete(4)
    assert env.next_state.shape == (n, 4) and env.next_state.dtype == np.int64
    assert env.P.shape == (n, 4, n) and env.R.shape == (n, 4)
    assert env.terminal.dtype == bool and np.flatnonzero(env.terminal).tolist() == [IDX[G1]]
    np.testing.assert_allclose(env.P.sum(axis=2), 1.0, atol=1e-15)
    assert (env.P >= 0).all()


def test_open_cell_two_thirds_and_three_ninths():
    env = GridWorld()
    assert _p(env, (2, 2), UP) == pytest.approx({(1, 2): 2 / 3, (3, 2): 1 / 9, (2, 1): 1 / 9, (2, 3): 1 / 9}, abs=1e-15)
    assert _p(env, (2, 2), RIGHT) == pytest.approx(
        {(2, 3): 2 / 3, (1, 2): 1 / 9, (3, 2): 1 / 9, (2, 1): 1 / 9}, abs=1e-15
    )


def test_corner_cell_walls_keep_the_agent_in_place():
    env = GridWorld()
    # (1, 1): up and left are walls.
    assert _p(env, START, UP) == pytest.approx({(1, 1): 2 / 3 + 1 / 9, (2, 1): 1 / 9, (1, 2): 1 / 9}, abs=1e-15)
    assert _p(env, START, DOWN) == pytest.approx({(2, 1): 2 / 3, (1, 1): 2 / 9, (1, 2): 1 / 9}, abs=1e-15)


def test_hallway_cell():
    env = GridWorld()
    # (3, 6) joins the two upper rooms; up and down are walls.
    assert _p(env, (3, 6), RIGHT) == pytest.approx({(3, 7): 2 / 3, (3, 5): 1 / 9, (3, 6): 2 / 9}, abs=1e-15)
    assert _p(env, (3, 6), UP) == pytest.approx({(3, 6): 2 / 3 + 1 / 9, (3, 5): 1 / 9, (3, 7): 1 / 9}, abs=1e-15)


def test_goal_absorbing_and_expected_reward():
    env = GridWorld(goal_reward=2.0, step_reward=-0.1)
    g = IDX[G1]
    assert (env.P[g, :, g] == 1.0).all() and (env.R[g] == 0.0).all()
    above = IDX[(6, 9)]  # the goal hallway is below (6, 9)
    assert env.R[above, DOWN] == pytest.approx(2 / 3 * 2.0 + 1 / 3 * -0.1)
    assert env.R[above, UP] == pytest.approx(1 / 9 * 2.0 + 8 / 9 * -0.1)
    assert env.R[IDX[START], UP] == pytest.approx(-0.1)


def test_slip_parameter_and_deterministic_moves():
    env = GridWorld(slip=0.3)
    assert _p(env, (2, 2), DOWN) == pytest.approx({(3, 2): 0.7, (1, 2): 0.1, (2, 1): 0.1, (2, 3): 0.1})
    det = GridWorld(slip=0.0)
    assert set(np.unique(det.P)) == {0.0, 1.0}
    np.testing.assert_array_equal(det.P[~det.terminal].argmax(axis=2), det.next_state[~det.terminal])


def test_next_state_is_layout_geometry():
    env = GridWorld()
    for s, (r, c) in enumerate(FOUR_ROOMS.cells):
        for a, (dr, dc) in enumerate(worlds.layout.MOVES):
            target = (r + dr, c + dc)
            expected = IDX[target] if FOUR_ROOMS.is_free(target) else s
            assert env.next_state[s, a] == expected


# ----------------------------------------------------------------------------- sampled dynamics
def test_single_env_frequencies_match_P():
    env = GridWorld(start=None)
    counts = np.zeros_like(env.P, dtype=np.int64)
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 4, 150_000).tolist()
    s, _ = env.reset(seed=1)
    for a in actions:
        nxt, _, term, trunc, _ = env.step(a)
        counts[s, a, nxt] += 1
        s = env.reset()[0] if term or trunc else nxt
    assert _chi2_pvalue(counts, env.P) > 1e-4


def test_batched_frequencies_match_P():
    env = BatchedGridWorld(4096, start=None)
    np.testing.assert_array_equal(env.P, GridWorld(start=None).P)
    counts = np.zeros(env.P.size, dtype=np.int64)
    rng = np.random.default_rng(2)
    obs = env.reset(seed=2)
    for _ in range(40):
        a = rng.integers(0, 4, env.n_envs)
        nxt, _, _, _ = env.step(a)
        counts += np.bincount((obs * 4 + a) * env.n_cells + env.final_obs, minlength=env.P.size)
        obs = nxt
    assert _chi2_pvalue(counts.reshape(env.P.shape), env.P) > 1e-4


def test_batched_slip_probabilities_for_other_slips():
    # Thresholds of slip = 0.3 fall inside other byte buckets than 1/3; check the marginal slip rate.
    for slip in (0.3, 0.5, 0.0):
        env = BatchedGridWorld(65536, start=(2, 2), slip=slip)
        env.reset(seed=3)
        env.step(np.full(env.n_envs, DOWN))
        moved = env.final_obs
        frac = np.bincount(moved, minlength=env.n_cells)[[IDX[(3, 2)], IDX[(1, 2)], IDX[(2, 1)], IDX[(2, 3)]]] / 65536
        expected = np.array([1 - slip, slip / 3, slip / 3, slip / 3])
        sd = np.sqrt(expected * (1 - expected) / 65536)
        assert np.all(np.abs(frac - expected) <= 5 * sd + 1e-12), (slip, frac)


def test_mean_steps_to_goal_matches_linear_solve():
    """Random-policy first-passage time from START to G1: Monte Carlo (batched) vs (I − Q) t = 1."""
    env = BatchedGridWorld(2048, slip=SLIP)
    live = ~env.terminal
    Q = env.P.mean(axis=1)[np.ix_(live, live)]
    t = np.linalg.solve(np.eye(live.sum()) - Q, np.ones(live.sum()))
    exact = t[np.flatnonzero(live).tolist().index(IDX[START])]
    rng = np.random.default_rng(4)
    env.reset(seed=4)
    first = np.zeros(env.n_envs, dtype=np.int64)
    steps = 0
    while (first == 0).any():
        steps += 1
        _, _, term, _ = env.step(rng.integers(0, 4, env.n_envs))
        first[(first == 0) & term] = steps
    mean, se = first.mean(), first.std() / np.sqrt(env.n_envs)
    assert abs(mean - exact) < 4 * se, (mean, exact, se)


def test_agent_never_leaves_free_cells():
    env = GridWorld(start=None, slip=0.5, max_episode_steps=300)
    s, _ = env.reset(seed=5)
    rng = np.random.default_rng(5)
    for a in rng.integers(0, 4, 30_000).tolist():
        nxt, _, term, trunc, _ = env.step(a)
        assert 0 <= nxt < 104 and type(nxt) is int
        assert nxt == s or nxt in env.next_state[s]
        assert env.cell == FOUR_ROOMS.cells[nxt]
        s = env.reset()[0] if term or trunc else nxt
    benv = BatchedGridWorld(1024, start=None, slip=0.5, max_episode_steps=50)
    obs = benv.reset(seed=5)
    for _ in range(200):
        nxt, _, _, _ = benv.step(rng.integers(0, 4, benv.n_envs))
        reached = benv.final_obs
        assert ((reached == obs) | (benv.next_state[obs] == reached[:, None]).any(axis=1)).all()
        assert nxt.dtype == np.int64 and nxt.min() >= 0 and nxt.max() < 104
        obs = nxt


# ----------------------------------------------------------------------------- episodes
def test_wall_is_stay():
    env = GridWorld(slip=0.0)
    env.reset(seed=0)
    assert env.step(UP)[0] == IDX[START]
    assert env.step(LEFT)[0] == IDX[START]
    assert env.step(RIGHT)[0] == IDX[(1, 2)]


def test_goal_terminates_with_reward_and_stays_absorbing():
    env = GridWorld(start=(6, 9), slip=0.0, step_reward=-0.5)
    env.reset(seed=0)
    assert env.step(UP)[:4] == (IDX[(5, 9)], -0.5, False, False)
    env.step(DOWN)
    obs, reward, term, trunc, _ = env.step(DOWN)
    assert (obs, reward, term, trunc) == (IDX[G1], 1.0, True, False)
    assert env.step(LEFT)[:3] == (IDX[G1], 0.0, True)


def test_truncation_at_max_episode_steps():
    env = GridWorld(slip=0.0, max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(UP)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    env.reset()
    assert env.step(UP)[3] is False
    # Through gymnasium.make's TimeLimit as well.
    wrapped = gym.make("worlds/GridFourRooms-v0", max_episode_steps=3, slip=0.0)
    wrapped.reset(seed=0)
    assert [wrapped.step(UP)[3] for _ in range(3)] == [False, False, True]


def test_batched_autoreset_and_final_obs():
    env = BatchedGridWorld(3, start=(6, 9), slip=0.0, max_episode_steps=2)
    assert env.reset(seed=0).tolist() == [IDX[(6, 9)]] * 3
    obs, reward, term, trunc = env.step(np.array([DOWN, UP, LEFT]))
    assert obs.tolist() == [IDX[(6, 9)], IDX[(5, 9)], IDX[(6, 8)]]  # copy 0 reached the goal and restarted
    assert env.final_obs.tolist() == [IDX[G1], IDX[(5, 9)], IDX[(6, 8)]]
    assert reward.tolist() == [1.0, 0.0, 0.0] and term.tolist() == [True, False, False]
    assert trunc.tolist() == [False, False, False]
    obs, reward, term, trunc = env.step(np.array([UP, UP, UP]))
    assert trunc.tolist() == [False, True, True] and term.tolist() == [False, False, False]
    assert obs.tolist() == [IDX[(5, 9)], IDX[(6, 9)], IDX[(6, 9)]]
    assert env.final_obs.tolist() == [IDX[(5, 9)], IDX[(4, 9)], IDX[(5, 8)]]


def test_uniform_start_excludes_goal():
    env = GridWorld(start=None, goal=G2)
    env.reset(seed=0)
    starts = np.bincount([env.reset()[0] for _ in range(20_600)], minlength=104)
    assert starts[IDX[G2]] == 0
    others = np.delete(starts, IDX[G2])
    assert stats.chisquare(others).pvalue > 1e-4
    benv = BatchedGridWorld(20_600, start=None, goal=G2)
    counts = np.bincount(benv.reset(seed=0), minlength=104)
    assert counts[IDX[G2]] == 0 and stats.chisquare(np.delete(counts, IDX[G2])).pvalue > 1e-4


def test_start_and_goal_specs():
    layout = Layout.from_string("#######\n#S...G#\n#######")
    env = GridWorld(layout=layout, start="S", goal="G", slip=0.0)
    assert env.reset(seed=0) == (0, {"cell": (1, 1)})
    assert GridWorld(start=np.int64(0), goal=IDX[G2]).goal_cell == G2
    assert env.reset(options={"start": (1, 3)})[0] == 2


def test_same_seed_same_trajectory():
    def run(seed):
        env = GridWorld(start=None, max_episode_steps=40)
        out = [env.reset(seed=seed)[0]]
        for a in np.random.default_rng(0).integers(0, 4, 2000).tolist():
            obs, r, term, trunc, _ = env.step(a)
            out.append((obs, r, term, trunc))
            if term or trunc:
                out.append(env.reset()[0])
        return out

    assert run(7) == run(7)
    assert run(7) != run(8)

    def brun(seed):
        env = BatchedGridWorld(64, start=None, max_episode_steps=40)
        out = [env.reset(seed=seed)]
        for a in np.random.default_rng(0).integers(0, 4, (100, 64)):
            out.extend(env.step(a))
        return np.concatenate([x.astype(float) for x in out])

    np.testing.assert_array_equal(brun(7), brun(7))
    assert not np.array_equal(brun(7), brun(8))


def test_reseeding_mid_stream_restarts_the_stream():
    env = GridWorld()
    env.reset(seed=3)
    first = [env.step(RIGHT)[0] for _ in range(10)]
    env.reset(seed=3)
    assert [env.step(RIGHT)[0] for _ in range(10)] == first


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "kwargs, match, where",
    [
        ({"goal": (0, 0)}, "goal: cell \\(0, 0\\) is a wall", (1, 1)),
        ({"start": (6, 1)}, "start: cell \\(6, 1\\) is a wall", (7, 2)),
        ({"goal": (20, 3)}, "outside the map", (21, 4)),
        ({"start": G1}, "is the goal cell", (8, 10)),
        ({"goal": "Q"}, "no cell named 'Q'", (None, None)),
        ({"goal": 104}, "out of range", (None, None)),
        ({"goal": (1, 1.5)}, "pair of integers", (None, None)),
    ],
)
def test_bad_start_or_goal(kwargs, match, where):
    for cls in (GridWorld, lambda **kw: BatchedGridWorld(4, **kw)):
        with pytest.raises(LayoutError, match=match) as err:
            cls(**kwargs)
        assert (err.value.line, err.value.column) == where


def test_unreachable_goal_names_goal():
    layout = Layout.from_string("#######\n#..#..#\n#######")
    with pytest.raises(LayoutError, match="unreachable") as err:
        GridWorld(layout=layout, start=(1, 1), goal=(1, 5))
    assert (err.value.line, err.value.column) == (2, 6)
    with pytest.raises(LayoutError, match="unreachable"):
        GridWorld(layout=layout, start=None, goal=(1, 5))


@pytest.mark.parametrize("slip", [-0.01, 1.0, 1.5, float("nan")])
def test_bad_slip(slip):
    with pytest.raises(ValueError, match=r"GridWorld: slip = .*: must be a finite real number in \[0, 1\)$"):
        GridWorld(slip=slip)
    with pytest.raises(ValueError, match=r"BatchedGridWorld: slip = .*: must be a finite real number in \[0, 1\)$"):
        BatchedGridWorld(4, slip=slip)


def test_bad_arguments_and_actions():
    with pytest.raises(ValueError, match="max_episode_steps"):
        GridWorld(max_episode_steps=0)
    with pytest.raises(ValueError, match="goal_reward"):
        GridWorld(goal_reward=float("inf"))
    with pytest.raises(ValueError, match="render_mode"):
        GridWorld(render_mode="human")
    with pytest.raises(ValueError, match="n_envs"):
        BatchedGridWorld(0)
    env = GridWorld(slip=0.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (4, -1, 1.5, "up", None):
        with pytest.raises(ValueError, match="action must be an integer in 0..3"):
            env.step(bad)
    assert env.step(np.int64(RIGHT))[0] == IDX[(1, 2)]  # numpy integers are accepted
    benv = BatchedGridWorld(4)
    with pytest.raises(RuntimeError, match="reset"):
        benv.step(np.zeros(4, dtype=int))
    benv.reset(seed=0)
    for bad in (np.array([0, 1, 2, 4]), np.array([0, -1, 0, 0]), np.zeros(3, dtype=int), np.zeros(4)):
        with pytest.raises(ValueError, match="actions must be"):
            benv.step(bad)
    benv.step(np.array([0, 1, 2, 3], dtype=np.uint8))


# ----------------------------------------------------------------------------- gymnasium
def test_check_env_and_make():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("worlds/GridFourRooms-v0", render_mode="rgb_array")
        check_env(env.unwrapped)
    assert isinstance(env.unwrapped, GridWorld)
    obs, info = env.reset(seed=0)
    assert obs == IDX[START] and info["cell"] == START
    assert isinstance(gym.make("worlds:worlds/GridFourRooms-v0").unwrapped, GridWorld)


# ----------------------------------------------------------------------------- rendering
def test_render_image_agent_and_overlay():
    env = GridWorld(render_mode="rgb_array", cell_px=12)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (13 * 12, 13 * 12, 3) and img.dtype == np.uint8
    centre = lambda cell: img[cell[0] * 12 + 6, cell[1] * 12 + 6]  # noqa: E731
    assert tuple(centre(START)) == worlds.grid.AGENT_RGB
    assert tuple(centre(G1)) == worlds.grid.GOAL_RGB
    assert tuple(centre((0, 0))) == worlds.grid.WALL_RGB
    env.step(RIGHT)
    assert not np.array_equal(env.render(), img)

    plain = env.render()
    values = np.linspace(0.0, 1.0, 104)
    env.set_overlay(values=values)
    coloured = env.render()
    assert (coloured != plain).any(axis=2).sum() > 50 * 12 * 12
    arrows = np.full(104, RIGHT)
    env.set_overlay(values=values, policy=arrows)
    both = env.render()
    assert (both != coloured).any(axis=2).sum() > 104 * 10
    env.set_overlay()
    np.testing.assert_array_equal(env.render(), plain)
    with pytest.raises(ValueError, match="values must have shape"):
        env.set_overlay(values=np.zeros(5))
    with pytest.raises(ValueError, match="policy actions"):
        env.set_overlay(policy=np.full(104, 4))


def test_draw_grid_standalone():
    values = np.arange(104, dtype=float)
    values[0] = np.nan
    policy = np.full(104, -1)
    policy[IDX[(2, 2)]] = UP
    img = draw_grid(FOUR_ROOMS, values=values, policy=policy, agent=G2, goal=[G1, (1, 11)], cell_px=10)
    assert img.shape == (130, 130, 3) and img.dtype == np.uint8
    assert tuple(img[15, 15]) == worlds.grid.FLOOR_RGB  # NaN value: plain floor
    assert tuple(img[15, 115]) == worlds.grid.GOAL_RGB
    assert tuple(img[95, 95]) == worlds.grid.AGENT_RGB
    # Low values dark, high values bright; the arrow at (2, 2) points up (dark pixels above the centre).
    assert img[25, 15].sum() < img[115, 115].sum()
    cell = img[20:30, 20:30]
    assert (cell == worlds.grid.ARROW_RGB).all(axis=2)[:5].sum() > (cell == worlds.grid.ARROW_RGB).all(axis=2)[5:].sum()
    # A fixed colour range: 0.5 on [0, 1] is viridis' middle anchor wherever the other values lie.
    mid = draw_grid(FOUR_ROOMS, values=np.r_[0.5, np.full(103, 7.0)], vmin=0.0, vmax=1.0, cell_px=10)
    assert tuple(mid[15, 15]) == (33, 145, 140) and tuple(mid[25, 15]) == (253, 231, 37)
    with pytest.raises(ValueError, match="policy must be an integer array"):
        draw_grid(FOUR_ROOMS, policy=np.zeros(104))


def test_human_window_through_gymnasium_wrapper(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from gymnasium.wrappers import HumanRendering

    env = HumanRendering(gym.make("worlds/GridFourRooms-v0", render_mode="rgb_array"))
    env.reset(seed=0)
    env.step(DOWN)
    env.close()
