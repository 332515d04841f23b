"""Option discovery (betweenness, eigenoptions, covering options, SR options) against exact truth."""

import networkx as nx
import numpy as np
import pytest

from options.discovery import (
    METHODS, adjacency, algebraic_connectivity, betweenness_options, cover_statistics, covering_edges,
    covering_options, discover, eigenoptions, eigenpurpose_option, empirical_model, expected_durations,
    hitting_times, laplacian, laplacian_eigenvectors, limit_initiation, point_option, sr_eigenvectors, sr_options,
    successor_representation,
)
from options.graph import discover_options
from options.models import TabularMDP, expected_steps, primitive_options
from options.option import TabularOption
from options.core.transition import Transition
from worlds.grid import slip_model, successor_table
from worlds.layout import Layout
from worlds.layout_gen import random_layout
from worlds.layouts import FOUR_ROOMS

N = FOUR_ROOMS.n_cells
NEXT = successor_table(FOUR_ROOMS)


def free(slip):
    return slip_model(NEXT, np.zeros(N, bool), slip)


def random_walk(next_state, steps, seed=0):
    """Uniformly random primitive steps from state 0, as Transitions."""
    rng = np.random.default_rng(seed)
    s, out = 0, []
    for a in rng.integers(next_state.shape[1], size=steps).tolist():
        t = int(next_state[s, a])
        out.append(Transition.step(s, a, 0.0, t, 0.9))
        s = t
    return out


def walk_policy(next_state):
    n, n_actions = next_state.shape
    P_pi = np.zeros((n, n))
    np.add.at(P_pi, (np.repeat(np.arange(n), n_actions), next_state.ravel()), 1.0 / n_actions)
    return P_pi


def same_span(A, B):
    """Columns of A and B (orthonormal) span the same subspace."""
    return np.allclose(A @ A.T, B @ B.T, atol=1e-8)


@pytest.fixture(scope="module")
def samples():
    ts = random_walk(NEXT, 20_000)
    seen = {(t.obs, t.action) for t in ts}
    assert len(seen) == N * 4                                  # every (s, a), so every edge, was tried
    return ts


# ---------------------------------------------------------------- Laplacian closed forms
@pytest.mark.parametrize("n", [5, 12])
def test_normalized_laplacian_of_a_path_has_cosine_eigenvectors(n):
    values, E = laplacian_eigenvectors(nx.to_numpy_array(nx.path_graph(n)))
    j = np.arange(n)
    d = np.where((j == 0) | (j == n - 1), 1.0, 2.0)
    for k in range(n):
        np.testing.assert_allclose(values[k], 1 - np.cos(np.pi * k / (n - 1)), atol=1e-12)
        v = np.sqrt(d) * np.cos(np.pi * k * j / (n - 1))
        v /= np.linalg.norm(v)
        assert min(np.abs(E[:, k] - v).max(), np.abs(E[:, k] + v).max()) < 1e-9


def test_normalized_laplacian_of_a_ring_has_cosine_and_sine_eigenspaces():
    n = 10
    values, E = laplacian_eigenvectors(nx.to_numpy_array(nx.cycle_graph(n)))
    j = np.arange(n)
    np.testing.assert_allclose(E[:, 0] * np.sign(E[0, 0]), np.full(n, 1 / np.sqrt(n)), atol=1e-12)
    for k in range(1, n // 2):
        np.testing.assert_allclose(values[2 * k - 1:2 * k + 1], 1 - np.cos(2 * np.pi * k / n), atol=1e-12)
        basis = np.stack([np.cos(2 * np.pi * k * j / n), np.sin(2 * np.pi * k * j / n)], axis=1)
        assert same_span(E[:, 2 * k - 1:2 * k + 1], np.linalg.qr(basis)[0])
    np.testing.assert_allclose(values[-1], 2.0, atol=1e-12)     # k = n/2: the alternating vector
    np.testing.assert_allclose(np.abs(E[:, -1]), 1 / np.sqrt(n), atol=1e-12)


def test_laplacian_forms_and_signs():
    W = nx.to_numpy_array(nx.star_graph(3))
    d = W.sum(axis=1)
    np.testing.assert_allclose(laplacian(W, normalized=False), np.diag(d) - W)
    L = laplacian(W)
    np.testing.assert_allclose(L @ np.sqrt(d), 0.0, atol=1e-12)   # D^{1/2} 1 is the 0-eigenvector
    _, E = laplacian_eigenvectors(W)
    lead = np.abs(E).argmax(axis=0)
    assert np.all(E[lead, np.arange(4)] > 0)


def test_eigenvectors_of_the_four_rooms_match_scipy_eigsh():
    from scipy.sparse import csr_array
    from scipy.sparse.linalg import eigsh

    L = laplacian(adjacency(FOUR_ROOMS))
    values, E = laplacian_eigenvectors(adjacency(FOUR_ROOMS))
    mu, F = eigsh(csr_array(L), k=8, sigma=-1e-3, which="LM")        # shift-invert: the 8 smallest
    order = np.argsort(mu)
    mu, F = mu[order], F[:, order]
    np.testing.assert_allclose(mu, values[:8], atol=1e-10)
    for i in range(8):                                                 # each eigsh vector lies in our eigenspace
        same = np.abs(values - mu[i]) < 1e-8
        B = E[:, same]
        np.testing.assert_allclose(B @ (B.T @ F[:, i]), F[:, i], atol=1e-8)
    np.testing.assert_allclose(L @ E, E * values[None, :], atol=1e-10)


# ---------------------------------------------------------------- eigenoptions
def test_eigenoptions_of_the_four_rooms_stop_at_the_maximum_of_their_eigenvector():
    P = free(0.0)
    options = eigenoptions(P, FOUR_ROOMS, k=4)
    assert [o.name for o in options] == [f"eigenoption {i}{s}" for i in range(1, 5) for s in "+-"]
    _, E = laplacian_eigenvectors(adjacency(FOUR_ROOMS))
    W = adjacency(FOUR_ROOMS)
    for o in options:
        i, sign = int(o.name.split()[1][:-1]), 1.0 if o.name.endswith("+") else -1.0
        e = sign * E[:, i]
        stop = o.beta == 1.0
        assert stop[np.argmax(e)]
        # a higher neighbour is worth e(s') − e(s) > 0, so the option stops only at local maxima ...
        assert all(e[s] >= e[np.flatnonzero(W[s])].max() for s in np.flatnonzero(stop))
        # ... and exactly where no path climbs with positive discounted gain (Bellman on the graph's edges)
        gain = np.where(W > 0, e[None, :] - e[:, None], -np.inf)
        V = np.zeros(N)
        for _ in range(400):
            V = np.maximum(0.0, (gain + 0.9 * V[None, :]).max(axis=1))
        np.testing.assert_array_equal(stop, (gain + 0.9 * V[None, :]).max(axis=1) <= 1e-9)
        np.testing.assert_array_equal(o.init, ~stop)
        assert np.all(o.actions[o.init] >= 0) and np.all(o.actions[stop] == -1)


def test_eigenpurpose_option_stops_at_the_maximum_of_a_ramp():
    P = free(1 / 3)
    e = np.arange(N, dtype=float)
    o = eigenpurpose_option(P, e, 0.9, "ramp")
    assert o.beta[N - 1] == 1.0 and not o.init[N - 1]
    assert o.init[0]


# ---------------------------------------------------------------- covering options
def test_covering_options_join_the_ends_of_a_path_and_raise_the_algebraic_connectivity():
    n = 9
    W = nx.to_numpy_array(nx.path_graph(n))
    edges, lam = covering_edges(W, 4)
    assert set(edges[0]) == {0, n - 1}
    np.testing.assert_allclose(lam[0], 2 * (1 - np.cos(np.pi / n)), atol=1e-12)      # path λ₂
    np.testing.assert_allclose(lam[1], 2 * (1 - np.cos(2 * np.pi / n)), atol=1e-12)  # ring λ₂
    # a rank-one PSD update never lowers λ₂; the ring's λ₂ is double, so one chord may leave it unchanged
    assert np.all(np.diff(lam) >= -1e-12) and lam[2] == pytest.approx(lam[1], abs=1e-12) and lam[4] > lam[2]
    np.testing.assert_allclose(lam[0], algebraic_connectivity(W))


def test_covering_options_on_the_four_rooms_raise_lambda2_every_time_and_take_shortest_paths():
    W = adjacency(FOUR_ROOMS)
    edges, lam = covering_edges(W, 6)
    assert np.all(np.diff(lam) > 1e-9)
    P = free(0.0)
    options = covering_options(P, FOUR_ROOMS, k=3)
    assert [o.name for o in options] == [f"covering {a} -> {b}" for u, v in edges[:3] for a, b in ((u, v), (v, u))]
    g = nx.from_numpy_array(W)
    mdp = TabularMDP(P, np.zeros((N, 4)), np.zeros(N, bool))
    for o in options:
        (src,), (dst,) = np.flatnonzero(o.init), np.flatnonzero(o.beta)
        goal_mdp = TabularMDP(mdp.P, mdp.R, o.beta == 1.0)
        assert expected_steps(goal_mdp, [o], np.zeros(N, int), int(src)) == nx.shortest_path_length(g, src, dst)


# ---------------------------------------------------------------- hitting and cover times
def test_hitting_times_solve_the_first_step_equations_and_the_path_closed_form():
    W = adjacency(FOUR_ROOMS)
    H = hitting_times(W)
    P = W / W.sum(axis=1, keepdims=True)
    for j in (0, 37, N - 1):                                           # h_j = 1 + P h_j off j, h_j(j) = 0
        rest = np.arange(N) != j
        h = np.linalg.solve(np.eye(N - 1) - P[np.ix_(rest, rest)], np.ones(N - 1))
        np.testing.assert_allclose(H[rest, j], h, rtol=1e-9)
        assert H[j, j] == 0.0
    n = 7                                                              # path 0 … n−1: H[0, n−1] = (n−1)²
    np.testing.assert_allclose(hitting_times(nx.to_numpy_array(nx.path_graph(n)))[0, n - 1], (n - 1) ** 2)
    stats = cover_statistics(nx.to_numpy_array(nx.path_graph(n)))
    assert stats["max_hitting_time"] == pytest.approx((n - 1) ** 2)
    assert stats["cover_time_bound"] == pytest.approx((n - 1) ** 2 * sum(1 / k for k in range(1, n)))


@pytest.mark.parametrize("world", ["four rooms", 0, 1, 2])
def test_covering_options_reduce_the_expected_cover_time_of_the_random_walk(world):
    layout = FOUR_ROOMS if world == "four rooms" else random_layout(world)
    W = adjacency(layout)
    edges, _ = covering_edges(W, 4)
    before = cover_statistics(W)
    shortcut, mean = W.copy(), before["mean_hitting_time"]
    for u, v in edges:                                                 # each option pair: one more edge u ~ v
        shortcut[u, v] += 1.0
        shortcut[v, u] += 1.0
        after = cover_statistics(shortcut)
        assert after["mean_hitting_time"] < mean
        mean = after["mean_hitting_time"]
    assert after["cover_time_bound"] < 0.65 * before["cover_time_bound"]
    assert after["mean_hitting_time"] < 0.65 * before["mean_hitting_time"]


# ---------------------------------------------------------------- limited initiation
def test_expected_durations_of_point_options_are_shortest_path_lengths_and_limit_initiation_keeps_the_basin():
    P = free(0.0)
    g = nx.from_numpy_array(adjacency(FOUR_ROOMS))
    o = point_option(P, 0, 60)
    d = expected_durations(P, o)
    dist = nx.single_source_shortest_path_length(g, 60)
    np.testing.assert_allclose(d[:60], [dist[s] for s in range(60)])
    wide = TabularOption("wide", np.arange(N) != 60, o.actions, o.beta)
    (near,) = limit_initiation([wide], P, 5)
    assert set(np.flatnonzero(near.init)) == {s for s in range(N) if 0 < dist[s] <= 5}
    np.testing.assert_array_equal(near.actions, o.actions)
    assert limit_initiation([o], P, 1) == []                          # state 0 is far from 60: nothing left
    loop = TabularOption("loop", np.ones(N, bool), np.zeros(N, int), np.zeros(N))
    assert np.all(np.isinf(expected_durations(P, loop)))              # never stops
    d_slip = expected_durations(free(1 / 3), o)
    assert np.all(np.isfinite(d_slip[:60])) and np.all(d_slip[:60] >= d[:60] - 1e-9)   # slips only delay it


def test_discover_with_a_radius_equals_limit_initiation_of_its_options():
    P = free(0.0)
    for method in ("betweenness", "eigenoptions"):
        same_options(discover(method, P, FOUR_ROOMS, 4, radius=3),
                     limit_initiation(discover(method, P, FOUR_ROOMS, 4), P, 3))
        for o in discover(method, P, FOUR_ROOMS, 4, radius=3):
            assert np.all(expected_durations(P, o)[o.init] <= 3)


def test_limited_initiation_keeps_first_episodes_no_longer_than_primitives_on_random_layouts():
    """Exact expected first-episode steps (every available option equally likely, Q₀ = 0) on random layouts."""
    from benchmarks.bench_discovery import first_episode_steps

    ratios = []
    for seed in range(6):
        layout = random_layout(seed)
        n = layout.n_cells
        P = slip_model(successor_table(layout), np.zeros(n, bool), 0.0)
        prims = primitive_options(n, 4)
        goals = [n - 1, n // 2, n // 3]
        base = np.mean([first_episode_steps(P, prims, g, 0) for g in goals])
        wide = prims + discover("betweenness", P, layout, 16)
        near = prims + discover("betweenness", P, layout, 16, radius=3)
        t_wide = np.mean([first_episode_steps(P, wide, g, 0) for g in goals])
        t_near = np.mean([first_episode_steps(P, near, g, 0) for g in goals])
        ratios.append((t_near / base, t_wide / base))
    near, wide = np.mean(ratios, axis=0)
    assert near < 1.0 < wide, ratios                                  # options that start anywhere trap the walk


# ---------------------------------------------------------------- successor representation
def test_td_successor_representation_approaches_the_closed_form():
    room = Layout.from_string("#######\n#.....#\n#.....#\n#.....#\n#######")
    nxt = successor_table(room)
    truth = np.linalg.inv(np.eye(room.n_cells) - 0.9 * walk_policy(nxt))
    walk = random_walk(nxt, 100_000, seed=3)
    short = successor_representation(walk[:5_000], room.n_cells, 0.9)
    psi = successor_representation(walk, room.n_cells, 0.9)
    err = np.abs(psi - truth).max()
    assert err < 0.15 and err < 0.5 * np.abs(short - truth).max()
    assert np.linalg.norm(psi - truth) < 0.05 * np.linalg.norm(truth)


def test_sr_eigenvectors_of_the_exact_sr_are_those_of_the_combinatorial_laplacian():
    P_pi = walk_policy(NEXT)
    np.testing.assert_allclose(P_pi, P_pi.T)
    psi = np.linalg.inv(np.eye(N) - 0.9 * P_pi)
    mu, E = sr_eigenvectors(psi, 3)
    nu, F = np.linalg.eigh(laplacian(adjacency(FOUR_ROOMS), normalized=False))
    np.testing.assert_allclose(mu, 1 / (1 - 0.9 * (1 - nu[1:4] / 4)), rtol=1e-10)
    for i in range(3):
        assert same_span(E[:, i:i + 1], F[:, i + 1:i + 2])


def test_sr_options_from_a_random_walk_stop_at_the_top_of_their_eigenpurpose(samples):
    options = sr_options(free(0.0), samples, k=2)
    assert len(options) == 4 and options[0].name == "sr eigenoption 1+"
    psi = successor_representation(samples, N, 0.9)
    _, E = sr_eigenvectors(psi, 2)
    for o, e in zip(options, [E[:, 0], -E[:, 0], E[:, 1], -E[:, 1]]):
        assert o.beta[np.argmax(e)] == 1.0


# ---------------------------------------------------------------- the same options from samples
def same_options(a, b):
    assert [o.name for o in a] == [o.name for o in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.init, y.init)
        np.testing.assert_array_equal(x.actions, y.actions)
        np.testing.assert_array_equal(x.beta, y.beta)


@pytest.mark.parametrize("method", ["betweenness", "eigenoptions", "covering"])
def test_options_from_covering_samples_equal_those_from_the_known_world(method, samples):
    P = free(0.0)
    np.testing.assert_array_equal(empirical_model(samples, N, 4), P)
    known = discover(method, P, FOUR_ROOMS, 3)
    same_options(discover(method, samples, samples, 3), known)
    same_options(discover(method, P, [(t.obs, t.next_obs) for t in samples], 3), known)
    same_options(discover(method, P, NEXT, 3), known)


def test_sr_options_on_the_empirical_model_equal_those_on_the_known_model(samples):
    same_options(sr_options(samples, samples, k=2), sr_options(free(0.0), samples, k=2))


def test_betweenness_options_are_those_of_discover_options():
    P = free(1 / 3)
    same_options(betweenness_options(P, FOUR_ROOMS, 4), discover_options(P, FOUR_ROOMS, 4)[1])


@pytest.mark.parametrize("slip", [0.0, 1 / 3])
def test_every_option_reaches_its_terminal_set_from_its_initiation_set(slip, samples):
    P = free(slip)
    for method in METHODS:
        for o in discover(method, P, samples if method == "sr" else FOUR_ROOMS, 2):
            mdp = TabularMDP(P, np.zeros((N, 4)), o.beta == 1.0)
            for s in np.flatnonzero(o.init & (o.beta < 1)).tolist():
                assert np.isfinite(expected_steps(mdp, [o], np.zeros(N, int), s)), (method, o.name, s)


# ---------------------------------------------------------------- bad input
def test_bad_input_raises_errors_naming_the_parameter():
    P = free(0.0)
    W = adjacency(FOUR_ROOMS)
    with pytest.raises(ValueError, match="k = .*: must be an integer ≥ 1"):
        eigenoptions(P, FOUR_ROOMS, k=0)
    with pytest.raises(ValueError, match="k must be below the number of states"):
        eigenoptions(P, FOUR_ROOMS, k=N)
    with pytest.raises(ValueError, match="gamma must be below 1"):
        eigenoptions(P, FOUR_ROOMS, gamma=1.0)
    with pytest.raises(ValueError, match="gamma = .*: must be a finite real number"):
        eigenpurpose_option(P, W[0], gamma=float("nan"))
    with pytest.raises(ValueError, match="eigenvector e must be"):
        eigenpurpose_option(P, np.zeros(3))
    with pytest.raises(ValueError, match="method must be one of"):
        discover("bottleneck", P, FOUR_ROOMS)
    with pytest.raises(TypeError, match="world must be"):
        eigenoptions(P, "four rooms")
    with pytest.raises(ValueError, match="world: the transition graph has 102 connected components"):
        covering_options(P, [(0, 1), (2, 3)], k=1)
    with pytest.raises(ValueError, match=r"world: sampled states must lie in \[0, 104\)"):
        eigenoptions(P, [(0, 200)])
    with pytest.raises(ValueError, match="dynamics must be P"):
        eigenoptions(P[:, :, :3], FOUR_ROOMS)
    with pytest.raises(TypeError, match="dynamics must be"):
        eigenoptions("P", FOUR_ROOMS)
    with pytest.raises(ValueError, match="source and target must differ"):
        point_option(P, 3, 3)
    with pytest.raises(ValueError, match="target must be a state"):
        point_option(P, 3, N)
    with pytest.raises(ValueError, match="W must be a symmetric"):
        laplacian(np.triu(W))
    with pytest.raises(ValueError, match="W: state 0 has no edge"):
        laplacian(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="lasts k=2 steps"):
        empirical_model([Transition.from_rewards(0, 1, [0.0, 0.0], 1, 0.9)], N, 4)
    with pytest.raises(ValueError, match=r"dynamics: actions must be integers in \[0, 4\)"):
        empirical_model([Transition.step(0, 7, 0.0, 1, 0.9)], N, 4)
    with pytest.raises(ValueError, match="n_states = .*: must be an integer ≥ 1"):
        successor_representation([(0, 1)], 0)
    with pytest.raises(ValueError, match="samples: no samples given"):
        successor_representation([], 3)
    with pytest.raises(ValueError, match="radius must be a number of steps ≥ 1, got 0"):
        limit_initiation([], P, 0)
    with pytest.raises(ValueError, match="radius must be a number of steps ≥ 1, got 'near'"):
        discover("covering", P, FOUR_ROOMS, 1, radius="near")
    with pytest.raises(TypeError, match="option must be a TabularOption"):
        expected_durations(P, "o")
    with pytest.raises(ValueError, match="the transition graph has 2 connected components"):
        hitting_times(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="alpha must be positive"):
        successor_representation([(0, 1)], 3, alpha=0.0)
