"""Hallway options on any layout: every room, dead-end rooms included, can be entered by an option."""

import warnings

import networkx as nx
import numpy as np
import pytest

from options.room_options import dead_end_rooms, entering_options, hallway_options
from options.models import TabularMDP, option_models, smdp_value_iteration
from worlds.grid import slip_model, successor_table
from worlds.layout import Layout
from worlds.layout_gen import random_layout
from worlds.layouts import FOUR_ROOMS

GAMMA = 0.9

# Rooms 0 (upper left) and 1 (upper right) are joined by two doors; room 2, below room 1, has one door.
DEAD_END = Layout.from_string("""
#########
#...#...#
#.......#
#...#...#
#.......#
######.##
#.......#
#.......#
#########
""")


def goal_mdp(layout, goal, slip=0.0):
    n = layout.n_cells
    terminal = np.zeros(n, bool)
    terminal[goal] = True
    P = slip_model(successor_table(layout), terminal, slip)
    R = np.einsum("sat,t->sa", P, terminal.astype(float))
    R[terminal] = 0.0
    return TabularMDP(P, R, terminal)


def trajectory(layout, option, s, limit=10_000):
    """The cells visited by a deterministic option started in ``s`` (deterministic moves)."""
    nxt = successor_table(layout)
    out = []
    for _ in range(limit):
        s = int(nxt[s, option.actions[s]])
        out.append(s)
        if option.beta[s] >= 1.0:
            return out
    raise AssertionError(f"{option.name} does not stop")


def enterable(layout, options, room_id):
    room = {layout.index[c] for c in layout.rooms[room_id]}
    for o in options:
        for s in np.flatnonzero(o.init).tolist():
            if s not in room and room & set(trajectory(layout, o, s)):
                return True
    return False


def test_the_dead_end_room_is_found_and_warned_about_when_no_option_enters_it():
    assert dead_end_rooms(DEAD_END) == [2] and dead_end_rooms(FOUR_ROOMS) == []
    with pytest.warns(UserWarning, match=r"rooms \[2\] have a single hallway"):
        plain = hallway_options(DEAD_END, enter_dead_ends=False)
    assert not enterable(DEAD_END, plain, 2)
    opts = hallway_options(DEAD_END)
    assert [o.name for o in opts[:len(plain)]] == [o.name for o in plain]
    assert [o.name for o in opts[len(plain):]] == ["enter room 2 via hallway (5, 6)"]


def test_the_old_call_on_the_four_rooms_is_unchanged_and_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        opts = hallway_options(FOUR_ROOMS)
        assert len(opts) == 8 and entering_options(FOUR_ROOMS) == []
        assert len(hallway_options(FOUR_ROOMS, enter_dead_ends=False)) == 8


@pytest.mark.parametrize("layout", [DEAD_END] + [random_layout(s) for s in range(6)], ids=lambda x: "layout")
def test_every_room_is_enterable_by_some_option(layout):
    opts = hallway_options(layout)
    assert all(enterable(layout, opts, r) for r in range(len(layout.rooms)))


@pytest.mark.parametrize("slip", [0.0, 1 / 3])
def test_entering_option_walks_a_shortest_path_through_the_door_to_the_first_interior_cell(slip):
    (o,) = entering_options(DEAD_END)
    door, inside = DEAD_END.index[(5, 6)], DEAD_END.index[(6, 6)]
    beyond = {DEAD_END.index[c] for c in DEAD_END.rooms[1]}
    doors_of_1 = {DEAD_END.index[h] for h in DEAD_END.hallways if 1 in DEAD_END.hallway_rooms[h]} - {door}
    assert set(np.flatnonzero(o.init)) == beyond | doors_of_1 | {door}
    assert set(np.flatnonzero(o.beta == 0.0)) == beyond | {door}
    if slip == 0.0:
        mdp = goal_mdp(DEAD_END, inside)
        M = option_models(TabularMDP(mdp.P, mdp.R, np.zeros(DEAD_END.n_cells, bool)), [o], GAMMA).M[0]
        for s in beyond:
            r, c = DEAD_END.cells[s]
            dist = abs(r - 5) + abs(c - 6) + 1                      # room 1 is convex: Manhattan to the door, +1
            assert M[s, inside] == pytest.approx(GAMMA ** dist, rel=1e-12)
    else:
        free = TabularMDP(slip_model(successor_table(DEAD_END), np.zeros(DEAD_END.n_cells, bool), slip),
                          np.zeros((DEAD_END.n_cells, 4)), np.zeros(DEAD_END.n_cells, bool))
        M = option_models(free, [o], 1.0).M[0]
        room2 = [DEAD_END.index[c] for c in DEAD_END.rooms[2]]
        for s in np.flatnonzero(o.init).tolist():                 # it stops in room 2 or leaves, never loops
            assert M[s].sum() == pytest.approx(1.0, abs=1e-9)
            assert M[s, room2].sum() > 0.0


@pytest.mark.parametrize("layout", [DEAD_END] + [random_layout(s) for s in range(4)], ids=lambda x: "layout")
def test_smdp_value_iteration_over_options_alone_reaches_a_goal_inside_every_dead_end_room(layout):
    start = 0
    for room_id in dead_end_rooms(layout):
        if layout.cells[start] in layout.rooms[room_id]:
            continue
        (door,) = [h for h in layout.hallways if room_id in layout.hallway_rooms[h]]
        inside = next(c for c in layout.neighbours(door) if layout.room_of(c) == room_id)
        mdp = goal_mdp(layout, layout.index[inside])
        with pytest.warns(UserWarning, match="single hallway"):
            plain = hallway_options(layout, enter_dead_ends=False)
        V_plain, _ = smdp_value_iteration(option_models(mdp, plain, GAMMA), mdp.terminal)
        V, _ = smdp_value_iteration(option_models(mdp, hallway_options(layout), GAMMA), mdp.terminal)
        d = nx.shortest_path_length(layout.graph, layout.cells[start], inside)
        assert V_plain[start] == 0.0                                  # unreachable without entering options
        assert GAMMA ** (3 * d) < V[start] <= GAMMA ** (d - 1) + 1e-12  # reward 1 on arrival: γ^(d−1) at best


def test_bad_input():
    with pytest.raises(TypeError, match="layout must be a worlds.layout.Layout, got str"):
        dead_end_rooms("#####")
    with pytest.raises(TypeError, match="enter_dead_ends must be a bool, got 1"):
        hallway_options(FOUR_ROOMS, enter_dead_ends=1)
