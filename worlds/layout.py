"""ASCII layouts shared by the discrete gridworld and the pymunk worlds.

A layout is a rectangular ASCII map:

====================  =========================================================
character             meaning
====================  =========================================================
``#``                 wall
``.`` or space        free cell
``+``                 free cell explicitly marked as a hallway
letter ``A``-``Z``,   free cell with a name (``S`` start, ``G`` goal, or any
``a``-``z``           region name; a letter repeated names a region of cells)
====================  =========================================================

Cells are ``(row, col)`` tuples, rows counted from the top.  Free cells are
indexed in row-major order (``layout.index[cell]``); that index is the
observation of the discrete gridworld, so tables are indexed by integers.

Hallways: if the map marks any cell with ``+`` exactly those cells are the
hallways; otherwise a hallway is a free cell that is a one-cell gap in a wall —
walls on both sides along one axis, free cells on both sides along the other,
and on each side an opening at least two cells wide (a free diagonal
neighbour), so that the cells of a one-wide corridor are not hallways.  Rooms are the
connected components of the free cells once hallways are removed, ordered by their first cell in row-major order.

Every error raised while parsing is a :class:`LayoutError` naming the line
and column (both 1-based) where the problem is.

Text forms: a *plain* text (it starts with the first row) is taken as written — only
empty lines before and after the map are dropped, so a column or row of spaces is a
column or row of free cells.  An *indented* text starts with a newline (a triple-quoted
string): the common indentation of its rows and a last all-space line (the closing
quotes' indentation) are removed; mark a free first column or last row there with ``.``.

Sizes: parsing, hallway detection, :attr:`Layout.graph`, :attr:`Layout.rooms` and
reachability checks are vectorised (numpy / scipy.sparse.csgraph) and take time and
memory linear in the cells; the networkx graph is built from an edge list only when
:attr:`Layout.graph` is read.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import networkx as nx

Cell = tuple[int, int]

WALL = "#"
FREE = frozenset(". ")
HALLWAY_MARK = "+"
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))
"""Action order of every grid: up, down, left, right as (drow, dcol)."""


_SMALL = 50_000
"""Maps with at most this many free cells find components without scipy."""

# Character classes of the map, by ASCII code.
_UNKNOWN, _WALL, _FREE, _MARK, _LETTER = 0, 1, 2, 3, 4
_KIND = np.zeros(256, dtype=np.int8)
_KIND[ord(WALL)] = _WALL
for _ch in FREE:
    _KIND[ord(_ch)] = _FREE
_KIND[ord(HALLWAY_MARK)] = _MARK
for _ch in "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz":
    _KIND[ord(_ch)] = _LETTER


def _map_lines(text: str) -> tuple[list[str], int, int]:
    """``(rows, first, indent)``: the map's rows, the 0-based line of the first one, the indentation removed.

    Empty lines (``""``) before and after the map are never rows.  A text that starts with a
    newline is *indented* (a triple-quoted string): the indentation common to its rows is
    removed (a row of only spaces counts all its spaces) and a last line of only spaces —
    the closing quotes' indentation — is not a row.  Otherwise nothing else is removed.
    """
    lines = text.split("\n")
    indented = len(lines) > 1 and lines[0] == ""
    first, last = 0, len(lines)
    while first < last and lines[first] == "":
        first += 1
    while last > first and lines[last - 1] == "":
        last -= 1
    if indented and last > first and not lines[last - 1].strip(" "):
        last -= 1
        while last > first and lines[last - 1] == "":
            last -= 1
    rows = lines[first:last]
    indent = 0
    if indented and rows:
        indent = min(len(row) - len(row.lstrip(" ")) for row in rows)
        rows = [row[indent:] for row in rows]
    return rows, first, indent


@contextmanager
def _gc_paused():
    """Pause the cyclic garbage collector while millions of small tuples are built (2x faster on big maps)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _unknown(ch: str, line: int, column: int) -> LayoutError:
    return LayoutError(f"unknown character {ch!r} (use '#', '.', ' ', '+' or a letter)", line, column)


class LayoutError(ValueError):
    """A malformed layout; the message names the line and column."""

    def __init__(self, message: str, line: int | None = None, column: int | None = None):
        where = "" if line is None else f"line {line}" + ("" if column is None else f", column {column}")
        super().__init__(f"{where}: {message}" if where else message)
        self.line = line
        self.column = column


@dataclass(frozen=True, eq=False)
class Layout:
    """A parsed ASCII map.  Build with :meth:`from_string`."""

    height: int
    width: int
    walls: frozenset[Cell]
    cells: tuple[Cell, ...]
    hallways: tuple[Cell, ...]
    named: dict[str, tuple[Cell, ...]] = field(default_factory=dict)
    text: str = ""

    # ------------------------------------------------------------------ parsing
    @classmethod
    def from_string(cls, text: str) -> Layout:
        """Parse an ASCII map; every row and column of the map is kept as written.

        Two forms (see :func:`_map_lines`):

        * plain — the text starts with the first row (``"#####\\n#...#\\n#####"``): nothing
          is removed but empty lines (``""``) before and after the map; a row or column of
          spaces is a row or column of free cells.
        * indented — the text starts with a newline (a triple-quoted string whose first line
          is empty): the common indentation of the rows is removed, and a last line of only
          spaces (the closing quotes' indentation) is not a row.  Mark a free first column
          or last row of an indented map with ``.``.

        Line and column numbers in errors count in the text as given.
        """
        if not isinstance(text, str):
            raise LayoutError(f"a layout is a str, got {type(text).__name__}")
        rows, first, indent = _map_lines(text)
        if not rows:
            raise LayoutError("the layout is empty")
        width = len(rows[0])
        # Rows up to the first ragged one are checked for characters first (row order, as written).
        ragged = next((r for r, row in enumerate(rows) if len(row) != width), len(rows))
        wide = next((r for r in range(ragged) if not rows[r].isascii()), ragged)
        kind = np.zeros((wide, width), dtype=np.int8)
        if wide:
            codes = np.frombuffer("".join(rows[:wide]).encode("ascii"), dtype=np.uint8).reshape(wide, width)
            kind = _KIND[codes]
            bad = np.flatnonzero(kind.reshape(-1) == _UNKNOWN)
            if bad.size:
                r, c = divmod(int(bad[0]), width)
                raise _unknown(rows[r][c], first + r + 1, indent + c + 1)
        if wide < ragged:  # a row with a non-ASCII character: report its first unknown character
            for c, ch in enumerate(rows[wide]):
                if not (ch.isascii() and _KIND[ord(ch)] != _UNKNOWN):
                    raise _unknown(ch, first + wide + 1, indent + c + 1)
        if ragged < len(rows):
            raise LayoutError(f"row has {len(rows[ragged])} columns, expected {width} (rows must be equal length)",
                              first + ragged + 1)
        free = kind != _WALL
        if not free.any():
            raise LayoutError("the layout has no free cell")
        fr, fc = np.nonzero(free)  # row-major order
        wr, wc = np.nonzero(~free)
        mr, mc = np.nonzero(kind == _MARK)
        named: dict[str, tuple[Cell, ...]] = {}
        lr, lc = np.nonzero(kind == _LETTER)
        if lr.size:
            letters = codes[lr, lc]
            for code in np.unique(letters):
                at = letters == code
                named[chr(int(code))] = tuple(zip(lr[at].tolist(), lc[at].tolist()))
        with _gc_paused():
            walls = frozenset(zip(wr.tolist(), wc.tolist()))
            cells = tuple(zip(fr.tolist(), fc.tolist()))
        layout = cls(
            height=len(rows),
            width=width,
            walls=walls,
            cells=cells,
            hallways=(),
            named=dict(sorted(named.items())),
            text="\n".join(rows),
        )
        hallways = tuple(zip(mr.tolist(), mc.tolist())) if mr.size else layout._detect_hallways()
        object.__setattr__(layout, "hallways", hallways)
        object.__setattr__(layout, "_first_line", first + 1)
        object.__setattr__(layout, "_indent", indent)
        if "S" in layout.named and "G" in layout.named:
            layout.check_reachable(layout.named_cell("S"), layout.named_cell("G"))
        return layout

    def _detect_hallways(self) -> tuple[Cell, ...]:
        """The one-cell gaps of the module docstring, vectorised over the padded free mask."""
        F = np.zeros((self.height + 2, self.width + 2), dtype=bool)
        rows, cols = self.cell_arrays
        F[rows + 1, cols + 1] = True
        H, W = self.height, self.width

        def at(dr: int, dc: int) -> np.ndarray:
            return F[1 + dr:H + 1 + dr, 1 + dc:W + 1 + dc]

        up, down, left, right = at(-1, 0), at(1, 0), at(0, -1), at(0, 1)
        ul, ur, dl, dr_ = at(-1, -1), at(-1, 1), at(1, -1), at(1, 1)
        # A gap opens onto an area at least two cells wide on each side (a diagonal
        # neighbour is free); a cell inside a one-wide corridor is not a hallway.
        vertical = ~left & ~right & up & down & (ul | ur) & (dl | dr_)
        horizontal = ~up & ~down & left & right & (ul | dl) & (ur | dr_)
        hall = F[1:H + 1, 1:W + 1] & (vertical | horizontal)
        hr, hc = np.nonzero(hall)
        return tuple(zip(hr.tolist(), hc.tolist()))

    # ------------------------------------------------------------------ queries
    def is_free(self, cell: Cell) -> bool:
        """True for a free cell inside the map."""
        return cell in self.index

    def where(self, cell: Cell) -> tuple[int, int]:
        """``(line, column)`` of a cell in the text given to :meth:`from_string`, 1-based."""
        return cell[0] + getattr(self, "_first_line", 1), cell[1] + getattr(self, "_indent", 0) + 1

    @cached_property
    def index(self) -> dict[Cell, int]:
        """Free cell -> integer index (row-major order)."""
        with _gc_paused():
            return {cell: i for i, cell in enumerate(self.cells)}

    @property
    def n_cells(self) -> int:
        return len(self.cells)

    def named_cell(self, name: str) -> Cell:
        """The single cell carrying letter ``name``."""
        if name not in self.named:
            raise LayoutError(f"the layout has no cell named {name!r} (named: {sorted(self.named)})")
        cells = self.named[name]
        if len(cells) != 1:
            raise LayoutError(f"{name!r} names {len(cells)} cells, expected exactly one")
        return cells[0]

    def cell(self, spec: Cell | str | int) -> Cell:
        """Resolve a cell given as ``(row, col)``, a letter, or an integer index."""
        if isinstance(spec, str):
            return self.named_cell(spec)
        if isinstance(spec, (int,)) and not isinstance(spec, bool):
            if not 0 <= spec < self.n_cells:
                raise LayoutError(f"cell index {spec} out of range [0, {self.n_cells})")
            return self.cells[spec]
        if len(spec) != 2 or any(isinstance(v, bool) or int(v) != v for v in spec):
            raise LayoutError(f"cell {spec!r} is not a (row, col) pair of integers")
        cell = (int(spec[0]), int(spec[1]))
        if not self.is_free(cell):
            what = "a wall" if cell in self.walls else "outside the map"
            line, col = self.where(cell)
            raise LayoutError(f"cell {cell} is {what}", line, col)
        return cell

    def neighbours(self, cell: Cell) -> list[Cell]:
        """Free 4-neighbours of ``cell`` in action order (up, down, left, right)."""
        r, c = cell
        return [n for dr, dc in MOVES if self.is_free(n := (r + dr, c + dc))]

    @cached_property
    def cell_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """int64 ``(rows, cols)`` of the free cells, in index order."""
        a = np.array(self.cells, dtype=np.int64).reshape(-1, 2)
        return a[:, 0].copy(), a[:, 1].copy()

    def _edges(self, keep: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Cell-index pairs ``(i, j)``, ``i < j``, of 4-neighbours (both kept), ordered by ``i`` then down, right."""
        n = self.n_cells
        rows, cols = self.cell_arrays
        ids = np.full((self.height + 2, self.width + 2), -1, dtype=np.int64)
        ids[rows + 1, cols + 1] = np.arange(n) if keep is None else np.where(keep, np.arange(n), -1)
        pairs = np.full((n, 2), -1, dtype=np.int64)  # [i, 0]: down neighbour, [i, 1]: right neighbour
        pairs[:, 0] = ids[rows + 2, cols + 1]
        pairs[:, 1] = ids[rows + 1, cols + 2]
        if keep is not None:
            pairs[~keep] = -1
        src = np.repeat(np.arange(n), 2)
        dst = pairs.reshape(-1)
        ok = dst >= 0
        return src[ok], dst[ok]

    @cached_property
    def graph(self) -> nx.Graph:
        """Undirected graph of free cells, edges between 4-neighbours (insertion order is deterministic).

        Built from a vectorised edge list in O(cells): nodes in index order, then for each cell in
        index order its edge down and its edge right.
        """
        import networkx as nx  # imported when a graph is first asked for: networkx takes 0.1 s to import

        g = nx.Graph()
        cells = self.cells
        src, dst = self._edges()
        with _gc_paused():
            g.add_nodes_from(cells)
            g.add_edges_from(zip(map(cells.__getitem__, src.tolist()), map(cells.__getitem__, dst.tolist())))
        return g

    def _components(self, keep: np.ndarray | None = None) -> np.ndarray:
        """int64 ``[n_cells]``: connected-component label of each (kept) cell, ``-1`` elsewhere.

        Labels number the components by their first cell in index order (0, 1, ...).
        """
        n = self.n_cells
        src, dst = self._edges(keep)
        if n <= _SMALL:
            # Union-find in Python: small maps (the gridworld's) never import scipy, whose
            # many module objects slow every later garbage collection of a learning run.
            parent = list(range(n))
            for i, j in zip(src.tolist(), dst.tolist()):
                while parent[i] != i:
                    parent[i] = i = parent[parent[i]]
                while parent[j] != j:
                    parent[j] = j = parent[parent[j]]
                if i != j:
                    parent[max(i, j)] = min(i, j)
            for i in range(n):  # parents have smaller indices: one pass resolves every root
                parent[i] = parent[parent[i]]
            labels = np.array(parent, dtype=np.int64)
        else:
            from scipy.sparse import coo_array
            from scipy.sparse.csgraph import connected_components

            adj = coo_array((np.ones(src.size, dtype=np.int8), (src, dst)), shape=(n, n))
            labels = connected_components(adj, directed=False)[1].astype(np.int64)
        if keep is not None:
            labels[~keep] = -1
        # Renumber by first occurrence in index order.
        valid = labels >= 0
        _, first = np.unique(labels[valid], return_index=True)
        order = np.argsort(first, kind="stable")
        remap = np.empty(order.size, dtype=np.int64)
        remap[order] = np.arange(order.size)
        out = np.full(n, -1, dtype=np.int64)
        uniq = np.unique(labels[valid])
        out[valid] = remap[np.searchsorted(uniq, labels[valid])]
        return out

    @cached_property
    def component(self) -> np.ndarray:
        """int64 ``[n_cells]``: the connected component of each free cell (first cell in index order first)."""
        return self._components()

    @cached_property
    def rooms(self) -> list[set[Cell]]:
        """Connected components of the free cells without the hallways, by first cell."""
        keep = np.ones(self.n_cells, dtype=bool)
        if self.hallways:
            keep[[self.index[h] for h in self.hallways]] = False
        labels = self._components(keep)
        ids = np.flatnonzero(keep)
        ids = ids[np.argsort(labels[ids], kind="stable")]
        cuts = np.flatnonzero(np.diff(labels[ids])) + 1
        cells = self.cells
        if not ids.size:
            return []
        with _gc_paused():
            return [set(map(cells.__getitem__, part.tolist())) for part in np.split(ids, cuts)]

    @cached_property
    def room_index(self) -> dict[Cell, int]:
        """Room cell -> index into :attr:`rooms` (hallways are absent)."""
        return {cell: i for i, room in enumerate(self.rooms) for cell in room}

    def room_of(self, cell: Cell) -> int | None:
        """Index of the room holding ``cell``, ``None`` for a hallway."""
        return self.room_index.get(cell)

    @cached_property
    def hallway_rooms(self) -> dict[Cell, tuple[int, ...]]:
        """Hallway -> sorted indices of the rooms it opens onto."""
        return {
            h: tuple(sorted({self.room_index[n] for n in self.neighbours(h) if n in self.room_index}))
            for h in self.hallways
        }

    def check_reachable(self, start: Cell, goal: Cell) -> None:
        """Raise :class:`LayoutError` naming the goal's line and column if it cannot be reached from ``start``."""
        if self.component[self.index[start]] != self.component[self.index[goal]]:
            line, col = self.where(goal)
            raise LayoutError(f"goal {goal} is unreachable from start {start}", line, col)

    def __str__(self) -> str:
        return self.text
