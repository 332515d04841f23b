"""Regions (initiation sets / terminations for continuous worlds) against the layout's own cells and rooms."""

from __future__ import annotations

import numpy as np
import pytest

from options.core import checkpoint
from options.room_options import hallway_options
from options.option import InitiationError, Option
from options.regions import (
    EVERYWHERE, NOWHERE, LogisticRegion, RegionError, at_hallway, hallway_regions, in_box, in_cells, in_room,
    predicate, within,
)
from worlds.layouts import FOUR_ROOMS as L


def centre(cell, dx=0.0, dy=0.0):
    r, c = cell
    return np.array([c + 0.5 + dx, L.height - r - 0.5 + dy, 0.0, 0.0])


def test_rooms_and_hallways_match_the_layout_at_every_cell():
    rooms = [in_room(L, i) for i in range(len(L.rooms))]
    halls = {h: at_hallway(L, h) for h in L.hallways}
    rng = np.random.default_rng(0)
    for cell in L.cells:
        for dx, dy in [(0, 0), *rng.uniform(-0.49, 0.49, (3, 2))]:
            obs = centre(cell, dx, dy)
            assert [r(obs) for r in rooms] == [L.room_of(cell) == i for i in range(len(L.rooms))]
            assert [halls[h](obs) for h in L.hallways] == [cell == h for h in L.hallways]


def test_cell_boundaries_follow_the_physics_frame():
    room0 = in_room(L, 0)       # cells rows 1-5, cols 1-5: x in [1, 6), y in [7, 12)
    assert room0([1.0, 7.0]) and room0([5.999, 11.999])
    assert not room0([6.0, 9.5]) and not room0([0.999, 9.5]) and not room0([3.0, 12.0])
    assert not room0([-5.0, 100.0])          # outside the map is in no room


def test_contains_batch_agrees_with_single_calls():
    region = in_room(L, 1) | at_hallway(L, (3, 6))
    assert region.name == "in room 1 | at hallway (3, 6)"
    room = in_room(L, 1)
    pts = np.random.default_rng(1).uniform(-1, 14, (500, 2))
    assert np.array_equal(room.contains_batch(pts), [room(p) for p in pts])


def test_composition_truth_tables_and_names():
    a = predicate("a", lambda o: o[0] > 0)
    b = predicate("b", lambda o: o[1] > 0)
    for x in (-1, 1):
        for y in (-1, 1):
            o = (x, y)
            assert (a & b)(o) == (x > 0 and y > 0)
            assert (a | b)(o) == (x > 0 or y > 0)
            assert (~a)(o) == (not x > 0)
    assert (a & b).name == "a & b" and (~a).name == "not a"
    assert (~(a | b)).name == "not (a | b)" and ((a | b) & a).name == "(a | b) & (a)"
    assert EVERYWHERE(None) and not NOWHERE(None)
    assert (a | (lambda o: True))((-1, -1))            # plain callables compose too


def test_within_and_box_boundaries():
    w = within((2.0, 3.0), 0.5)
    assert w([2.5, 3.0]) and w([2.0, 2.5]) and not w([2.36, 3.36])
    assert w.name == "within 0.5 of (2, 3)"
    box = in_box(0, 0, 1, 2, position=lambda o: (o["x"], o["y"]))
    assert box({"x": 1.0, "y": 2.0}) and not box({"x": 1.01, "y": 0.5})
    assert within((0, 0), 1.0).probability([0.5, 0.0]) == 1.0 and within((0, 0), 1.0).probability([2, 0]) == 0.0


@pytest.mark.parametrize("build, match", [
    (lambda: in_room(L, 4), "room 4 does not exist"),
    (lambda: in_room(L, True), "does not exist"),
    (lambda: at_hallway(L, (1, 1)), r"\(1, 1\) is not a hallway"),
    (lambda: in_cells(L, [(0, 0)], name="bad"), r"region 'bad': cell \(0, 0\) is a wall"),
    (lambda: in_cells(L, [], name="empty"), "has no cells"),
    (lambda: within((0, 0), 0.0), "radius must be a positive"),
    (lambda: in_box(1, 0, 0, 1), "x0 < x1"),
    (lambda: in_room(L, 0, position="xy"), "position must be a pair"),
])
def test_bad_regions_raise_specific_errors(build, match):
    with pytest.raises(RegionError, match=match):
        build()


def test_hallway_regions_match_the_discrete_hallway_options():
    """Initiation equals the tabular options' sets; termination equals β except on other hallways (crossed)."""
    cont = hallway_regions(L)
    disc = hallway_options(L)
    assert len(cont) == len(disc) == 8
    for (room, target, init, term), opt in zip(cont, disc):
        assert opt.name == f"room {room} -> hallway {target}"
        for cell in L.cells:
            obs, s = centre(cell), L.index[cell]
            assert init(obs) == bool(opt.init[s]), (opt.name, cell)
            other_hallway = cell in L.hallway_rooms and cell != target and room in L.hallway_rooms[cell]
            if not other_hallway:
                assert term(obs) == (opt.beta[s] == 1.0), (opt.name, cell)
            else:
                assert not term(obs)


def test_option_from_regions_refuses_to_start_outside_and_names_itself():
    room, target, init, term = hallway_regions(L)[0]
    opt = Option.from_skill(type("S", (), {"act": lambda self, o: np.zeros(2)})(), init, term, 10, name="to door")
    opt.check_initiation(centre((2, 2)))                       # inside room 0
    with pytest.raises(InitiationError, match="option 'to door' cannot start"):
        opt.check_initiation(centre((9, 9)))                   # room 3
    assert opt.termination(centre(target)) == 1.0 and opt.termination(centre((2, 2))) == 0.0


# ---------------------------------------------------------------- learned regions
def _half_plane_samples(n, rng):
    X = rng.uniform(-3, 3, (n, 2))
    y = X @ np.array([1.5, -1.0]) + 0.5 + rng.logistic(0, 0.3, n) > 0
    return X, y


def test_logistic_region_fit_is_the_penalised_maximum_likelihood():
    rng = np.random.default_rng(2)
    X, y = _half_plane_samples(400, rng)
    region = LogisticRegion.fit(list(X), y, name="learned", l2=0.1)
    A = np.hstack([X, np.ones((len(X), 1))])
    theta = np.append(region.weights, region.bias)
    p = 1 / (1 + np.exp(-A @ theta))
    grad = A.T @ (y - p) - 0.1 * np.append(region.weights, 0.0)
    assert np.max(np.abs(grad)) < 1e-6                          # stationarity: the optimum, not just a fit
    Xt, yt = _half_plane_samples(400, rng)
    assert region.accuracy(list(Xt), yt) > 0.9
    assert np.isclose(region.probability(Xt[0]), 1 / (1 + np.exp(-(Xt[0] @ region.weights + region.bias))))


def test_logistic_region_with_features_round_trips(tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.uniform(-2, 2, (300, 2))
    labels = np.hypot(pts[:, 0], pts[:, 1]) < 1.0                # a disk: linear in (x², y²)
    feats = lambda o: np.array([o[0] ** 2, o[1] ** 2])          # noqa: E731
    region = LogisticRegion.fit(list(pts), labels, features=feats, l2=1e-3)
    assert region.accuracy(list(pts), labels) > 0.97
    path = region.save(tmp_path / "region")
    back = LogisticRegion.load(path, features=feats)
    assert [back(p) for p in pts] == [region(p) for p in pts] and back.name == region.name
    with pytest.raises(checkpoint.CheckpointError):
        from options.learners import QLearning
        QLearning.load(path)


def test_logistic_region_needs_both_labels():
    with pytest.raises(RegionError, match="both labels"):
        LogisticRegion.fit([[0.0], [1.0]], [True, True])
    with pytest.raises(RegionError, match="2 observations but 3 labels"):
        LogisticRegion.fit([[0.0], [1.0]], [True, False, True])


# ---------------------------------------------------------------- abstractions and features
def test_room_and_cell_abstractions_follow_the_layout():
    from options.abstraction import AbstractionError, CellAbstraction, RoomAbstraction

    rooms, cells = RoomAbstraction(L), CellAbstraction(L)
    assert rooms.n_states == 8 and rooms.observation_space.n == 8 and cells.n_states == 104
    for cell in L.cells:
        obs = centre(cell, 0.3, -0.3)
        expected = L.room_of(cell) if L.room_of(cell) is not None else 4 + list(L.hallways).index(cell)
        assert rooms(obs) == expected and cells(obs) == L.index[cell]
    assert rooms.names[rooms.hallway_state((7, 9))] == "hallway (7, 9)"
    pts = np.array([centre(c)[:2] for c in L.cells] + [[0.5, 0.5]])
    assert rooms.batch(pts).tolist() == [rooms(p) for p in pts[:-1]] + [-1]
    with pytest.raises(AbstractionError, match=r"cell \(12, 0\), which has no abstract state"):
        rooms([0.5, 0.5])                                       # the wall corner


def test_feature_maps():
    from options.abstraction import Concat, OneHot, RBFFeatures, RoomAbstraction

    rbf = RBFFeatures(L, sigma=0.5)
    x = rbf(centre((2, 2)))
    assert x.shape == (105,) and np.isclose(x[:-1].sum(), 1.0) and x[-1] == 1.0
    assert int(np.argmax(x[:-1])) == L.index[(2, 2)]             # the nearest centre weighs most
    assert rbf.observation_space.contains(x)
    both = Concat([OneHot(RoomAbstraction(L)), rbf])
    y = both(centre((2, 2)))
    assert both.n_features == 113 and y[0] == 1.0 and y[:8].sum() == 1.0
    with pytest.raises(ValueError, match="sigma"):
        RBFFeatures(L, sigma=0.0)
