"""Random room-and-door layouts: rooms, doors as hallways, a connected map, dead-end rooms, one seed one map."""

import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest

from options.room_options import dead_end_rooms
from worlds.layout_gen import RoomGridSpec, random_layout, random_layouts

ROOT = Path(__file__).resolve().parent.parent


def room_graph(layout):
    g = nx.MultiGraph()
    g.add_nodes_from(range(len(layout.rooms)))
    g.add_edges_from(layout.hallway_rooms[h] for h in layout.hallways)
    return g


@pytest.mark.parametrize("seed", range(12))
def test_rooms_are_rectangles_joined_by_one_cell_doors_into_a_connected_map(seed):
    spec = RoomGridSpec()
    layout = random_layout(seed, spec)
    assert len(layout.rooms) == spec.rows * spec.cols
    for room in layout.rooms:
        rows, cols = {r for r, _ in room}, {c for _, c in room}
        assert len(room) == len(rows) * len(cols)                     # a full rectangle
        assert spec.min_size <= len(rows) <= spec.max_size and spec.min_size <= len(cols) <= spec.max_size
    assert all(len(layout.hallway_rooms[h]) == 2 for h in layout.hallways)
    free = set(layout.cells) - set(layout.hallways)
    assert free == set().union(*layout.rooms)                          # every free cell is a room cell or a door
    assert set(layout.component.tolist()) == {0}                       # one connected map
    g = room_graph(layout)
    assert nx.is_connected(g) and g.number_of_edges() >= spec.rows * spec.cols - 1


@pytest.mark.parametrize("seed", range(12))
def test_leaves_of_the_spanning_tree_stay_dead_end_rooms(seed):
    layout = random_layout(seed)
    g = room_graph(layout)
    dead = dead_end_rooms(layout)
    assert len(dead) >= 2                                              # a tree on ≥ 2 rooms has ≥ 2 leaves
    assert dead == sorted(r for r in g.nodes if g.degree(r) == 1)


def test_no_extra_doors_gives_the_spanning_tree_and_extra_doors_add_loops_to_it():
    extra = 0
    for seed in range(5):
        tree = room_graph(random_layout(seed, RoomGridSpec(rows=3, cols=4, extra_doors=0.0)))
        assert tree.number_of_edges() == 11 and nx.is_tree(nx.Graph(tree))
        full = room_graph(random_layout(seed, RoomGridSpec(rows=3, cols=4, extra_doors=1.0)))
        assert set(map(frozenset, tree.edges())) <= set(map(frozenset, full.edges()))   # the same tree
        extra += full.number_of_edges() - 11
    assert extra > 0


def test_one_seed_gives_the_same_map_in_a_new_process_and_seeds_differ():
    code = "from worlds.layout_gen import random_layout; print(random_layout(7).text)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.rstrip("\n") == random_layout(7).text
    texts = [layout.text for layout in random_layouts(10)]
    assert len(set(texts)) == 10
    assert texts[3] == random_layout(3).text
    assert [x.text for x in random_layouts(2, seed=5)] == [random_layout(5).text, random_layout(6).text]


@pytest.mark.parametrize("kwargs, match", [
    ({"rows": 0}, r"RoomGridSpec: rows = 0: must be an integer in \[1, 4096\]"),
    ({"rows": 5000}, r"RoomGridSpec: rows = 5000: must be an integer in \[1, 4096\]"),
    ({"rows": 4000, "cols": 4000}, "make a map of up to 576,048,001 cells: must be at most 16,777,216"),
    ({"cols": 1.5}, r"RoomGridSpec: cols = 1.5: must be an integer in \[1, 4096\] \(got float\)"),
    ({"rows": 1, "cols": 1}, "at least 2 rooms"),
    ({"min_size": 1}, r"RoomGridSpec: min_size = 1: must be an integer in \[2, 4096\]"),
    ({"min_size": 4, "max_size": 3}, "RoomGridSpec: min_size = 4 and max_size = 3: must be min_size ≤ max_size"),
    ({"extra_doors": 1.5}, r"RoomGridSpec: extra_doors = 1.5: must be a finite real number in \[0, 1\]"),
    ({"extra_doors": float("nan")}, r"RoomGridSpec: extra_doors = nan: must be a finite real number in \[0, 1\]"),
])
def test_bad_specs_raise_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RoomGridSpec(**kwargs)


def test_bad_seeds_and_counts_raise():
    with pytest.raises(ValueError, match=r"random_layout: seed = -1: must be an integer ≥ 0$"):
        random_layout(-1)
    with pytest.raises(ValueError, match=r"random_layout: seed = True: must be an integer ≥ 0 \(got bool\)"):
        random_layout(True)
    with pytest.raises(TypeError, match="spec must be a RoomGridSpec, got dict"):
        random_layout(0, {"rows": 2})
    with pytest.raises(ValueError, match=r"random_layouts: n = 0: must be an integer in \[1, 1048576\]"):
        random_layouts(0)
