"""Option discovery from the state-transition graph: betweenness, eigenoptions, covering options, SR options.

Every method returns :class:`~options.option.TabularOption` objects (initiation,
policy, termination) that any learner over options can use, and works from a known
world or from sampled experience:

* ``world`` gives the undirected transition graph — a :class:`~worlds.layout.Layout`,
  a successor table ``next_state[s, a]``, a ``networkx.Graph`` over states
  ``0 … n−1``, or samples: a sequence of :class:`~options.core.transition.Transition`
  or of ``(s, s')`` pairs (an edge per observed move ``s ≠ s'``, as
  :func:`options.graph.experience_graph`).  :func:`adjacency` is its matrix ``W``.
* ``dynamics`` trains the option policies — ``P[s, a, s']``, a
  :class:`~options.models.TabularMDP`, or a sequence of primitive transitions, whose
  empirical model :func:`empirical_model` is used (states and actions up to the largest
  seen; call it yourself to fix them).  Pass goal-free dynamics (nothing
  absorbing) to get reusable skills.

A sample that covers every edge gives the same graph as the layout, and one that tries
every action in every state of a deterministic world gives ``P̂ = P`` exactly, so the
options found from such samples are those found from the known world.

Methods (:data:`METHODS`, :func:`discover`):

1. ``"betweenness"`` — bottleneck subgoals by betweenness centrality and their
   subgoal options (:func:`options.graph.discover_options`; Şimşek & Barto 2008,
   "Skill characterization based on betweenness").
2. ``"eigenoptions"`` (Machado, Bellemare & Bowling 2017, "A Laplacian Framework for
   Option Discovery in Reinforcement Learning") — see :func:`eigenoptions`.
3. ``"covering"`` (Jinnai, Park, Abel & Konidaris 2019, "Discovering Options for
   Exploration by Minimizing Cover Time") — see :func:`covering_options`.
4. ``"sr"`` (Machado, Rosenbaum, Guo, Liu, Tesauro & Campbell 2018, "Eigenoption
   Discovery through the Deep Successor Representation") — see :func:`sr_options`.

**Initiation near the subgoal** (:func:`limit_initiation`, ``discover(..., radius=ρ)``): an
option may start only where its expected duration under the goal-free dynamics is at most
``ρ`` steps, the basin of its subgoal.  Options that may start almost anywhere pull every
random decision toward their few subgoals and trap first episodes far from a goal that is not
on their way (Jong, Hester & Stone 2008, "The utility of temporal abstraction in reinforcement
learning"); Machado et al. (2017) likewise stop an eigenoption where its eigenpurpose value is
≤ 0.  :func:`cover_statistics` measures what options add to exploration on the graph: the
expected hitting times of the random walk by one linear solve.

Eigenvectors are computed densely (``numpy.linalg.eigh``, O(n³)), which suits worlds
of up to a few thousand states.  Each eigenvector's sign is fixed so that its entry of
largest magnitude (the lowest index among ties) is positive, so results are a
function of the graph alone.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import networkx as nx
import numpy as np

from worlds.layout import Layout

from .graph import discover_options, transition_graph
from .models import TabularMDP, min_expected_steps
from .option import TabularOption
from .core.checks import check_count, check_gamma
from .core.transition import Transition

__all__ = [
    "METHODS",
    "adjacency",
    "empirical_model",
    "laplacian",
    "laplacian_eigenvectors",
    "eigenpurpose_option",
    "eigenoptions",
    "algebraic_connectivity",
    "covering_edges",
    "point_option",
    "covering_options",
    "successor_representation",
    "sr_eigenvectors",
    "sr_options",
    "betweenness_options",
    "expected_durations",
    "limit_initiation",
    "hitting_times",
    "cover_statistics",
    "discover",
]

Samples = Sequence[Transition] | Sequence[tuple[int, int]]
World = Layout | np.ndarray | nx.Graph | Samples
Dynamics = TabularMDP | np.ndarray | Sequence[Transition]


# ---------------------------------------------------------------- inputs
def _pair_arrays(samples: Samples, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``(s, s')`` integer arrays of a list of transitions or pairs."""
    items = list(samples)
    if not items:
        raise ValueError(f"{what}: no samples given")
    if isinstance(items[0], Transition):
        pairs = [(t.obs, t.next_obs) for t in items]
    else:
        pairs = items
    arr = np.asarray(pairs)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{what}: samples must be Transitions or (s, s') integer pairs, got {items[0]!r}")
    return arr[:, 0].astype(np.int64), arr[:, 1].astype(np.int64)


def adjacency(world: World, n_states: int | None = None) -> np.ndarray:
    """Symmetric 0/1 adjacency matrix ``W[s, s']`` of the undirected transition graph of ``world``.

    ``n_states`` is required for samples (unvisited states are isolated) and checked otherwise.
    """
    if isinstance(world, nx.Graph):
        n = world.number_of_nodes() if n_states is None else n_states
        if set(world.nodes) != set(range(n)):
            raise ValueError(f"world: graph nodes must be the states 0 … {n - 1}")
        W = nx.to_numpy_array(world, nodelist=range(n), weight=None)
    elif isinstance(world, Layout) or (isinstance(world, np.ndarray) and world.ndim == 2
                                       and np.issubdtype(world.dtype, np.integer)):
        W = nx.to_numpy_array(transition_graph(world), nodelist=range(_n_of(world)), weight=None)
    elif isinstance(world, Sequence) and not isinstance(world, (str, bytes)):
        if n_states is None:
            raise ValueError("n_states is required to build the graph from samples")
        s, t = _pair_arrays(world, "world")
        if s.min() < 0 or max(s.max(), t.max()) >= n_states or t.min() < 0:
            raise ValueError(f"world: sampled states must lie in [0, {n_states}), got "
                             f"[{min(s.min(), t.min())}, {max(s.max(), t.max())}]")
        W = np.zeros((n_states, n_states))
        move = s != t
        W[s[move], t[move]] = 1.0
        W[t[move], s[move]] = 1.0
    else:
        raise TypeError(f"world must be a Layout, a successor table, a networkx.Graph or a sequence of "
                        f"samples, got {type(world).__name__}")
    np.fill_diagonal(W, 0.0)
    W = (W > 0).astype(float)
    if n_states is not None and W.shape[0] != n_states:
        raise ValueError(f"world has {W.shape[0]} states, dynamics {n_states}")
    return W


def _n_of(world: Layout | np.ndarray) -> int:
    return world.n_cells if isinstance(world, Layout) else int(world.shape[0])


def empirical_model(transitions: Sequence[Transition], n_states: int, n_actions: int) -> np.ndarray:
    """Maximum-likelihood ``P̂[s, a, s'] = N(s, a, s') / N(s, a)``; an untried ``(s, a)`` stays in ``s``.

    Only primitive steps (``k = 1``) with integer actions in ``[0, n_actions)`` are accepted.
    """
    n_states = check_count(n_states, "n_states", optional=False)
    n_actions = check_count(n_actions, "n_actions", optional=False)
    items = list(transitions)
    if not items or not all(isinstance(t, Transition) for t in items):
        raise TypeError("dynamics: an empirical model needs a non-empty sequence of Transitions (with actions)")
    bad = next((t for t in items if t.k != 1), None)
    if bad is not None:
        raise ValueError(f"dynamics: transition {bad!r} lasts k={bad.k} steps, not a primitive step")
    s, t = _pair_arrays(items, "dynamics")
    a = np.asarray([t_.action for t_ in items])
    if not np.issubdtype(a.dtype, np.integer) or a.min() < 0 or a.max() >= n_actions:
        raise ValueError(f"dynamics: actions must be integers in [0, {n_actions}), got {a[:5].tolist()} …")
    if min(s.min(), t.min()) < 0 or max(s.max(), t.max()) >= n_states:
        raise ValueError(f"dynamics: states must lie in [0, {n_states})")
    counts = np.zeros((n_states, n_actions, n_states))
    np.add.at(counts, (s, a, t), 1.0)
    total = counts.sum(axis=2, keepdims=True)
    P = np.divide(counts, total, out=np.zeros_like(counts), where=total > 0)
    untried = np.argwhere(total[:, :, 0] == 0)
    P[untried[:, 0], untried[:, 1], untried[:, 0]] = 1.0
    return P


def _dynamics(dynamics: Dynamics) -> np.ndarray:
    """``P[s, a, s']`` of a TabularMDP, an array, or the empirical model of transitions
    (states up to the largest seen, actions up to the largest taken)."""
    if isinstance(dynamics, TabularMDP):
        return np.asarray(dynamics.P, float)
    if isinstance(dynamics, np.ndarray):
        P = np.asarray(dynamics, float)
        if P.ndim != 3 or P.shape[0] != P.shape[2] or not np.allclose(P.sum(axis=2), 1.0):
            raise ValueError(f"dynamics must be P[s, a, s'] with rows summing to 1, got shape {P.shape}")
        return P
    if isinstance(dynamics, Sequence) and dynamics and isinstance(dynamics[0], Transition):
        s, t = _pair_arrays(dynamics, "dynamics")
        actions = [x.action for x in dynamics]
        if not all(isinstance(a, (int, np.integer)) and not isinstance(a, bool) for a in actions):
            raise ValueError("dynamics: transitions must carry integer actions to estimate P[s, a, s']")
        return empirical_model(dynamics, int(max(s.max(), t.max())) + 1, int(max(actions)) + 1)
    raise TypeError(f"dynamics must be P[s, a, s'], a TabularMDP or a sequence of Transitions, "
                    f"got {type(dynamics).__name__}")


def _check_connected(W: np.ndarray) -> None:
    n_comp = nx.number_connected_components(nx.from_numpy_array(W))
    if n_comp != 1:
        raise ValueError(f"world: the transition graph has {n_comp} connected components; discovery needs a "
                         "connected graph (does the sample visit every state?)")


def _fix_signs(vectors: np.ndarray) -> np.ndarray:
    """Flip each column so that its entry of largest magnitude (lowest index among ties) is positive."""
    mag = np.abs(vectors)
    lead = np.argmax(mag >= mag.max(axis=0) * (1 - 1e-9), axis=0)
    return vectors * np.where(vectors[lead, np.arange(vectors.shape[1])] < 0, -1.0, 1.0)


# ---------------------------------------------------------------- Laplacian
def laplacian(W: np.ndarray, normalized: bool = True) -> np.ndarray:
    """``L = I − D^{-1/2} W D^{-1/2}`` (``normalized``) or ``L = D − W``, with ``D = diag(Σ_s' W[s, s'])``."""
    W = np.asarray(W, float)
    if W.ndim != 2 or W.shape[0] != W.shape[1] or not np.allclose(W, W.T) or np.any(W < 0):
        raise ValueError(f"W must be a symmetric non-negative square matrix, got shape {W.shape}")
    d = W.sum(axis=1)
    if not normalized:
        return np.diag(d) - W
    if np.any(d == 0):
        raise ValueError(f"W: state {int(np.flatnonzero(d == 0)[0])} has no edge; the normalised Laplacian "
                         "needs every degree positive")
    r = 1.0 / np.sqrt(d)
    return np.eye(len(d)) - r[:, None] * W * r[None, :]


def laplacian_eigenvectors(W: np.ndarray, normalized: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(λ, E)``: eigenvalues of :func:`laplacian` ascending and unit eigenvectors as columns of ``E``."""
    values, vectors = np.linalg.eigh(laplacian(W, normalized))
    return values, _fix_signs(vectors)


# ---------------------------------------------------------------- eigenoptions
def eigenpurpose_option(P: np.ndarray, e: np.ndarray, gamma: float = 0.9, name: str = "eigenoption",
                        tol: float = 1e-12) -> TabularOption:
    """The option that climbs ``e``: optimal for the eigenpurpose ``r(s, s') = e(s') − e(s)``.

    Value iteration on ``P`` with a stop action worth 0 (Machado et al. 2017)::

        Q(s, a) = Σ_s' P[s, a, s'] (e(s') − e(s) + γ V(s')),    V(s) = max(0, max_a Q(s, a))

    Termination ``β = 1`` where ``max_a Q(s, a) ≤ 0`` (no action has positive value; this
    includes every maximiser of ``e``, because a discounted sum of the telescoping rewards
    from ``s`` is at most ``max e − e(s)``), initiation everywhere else, policy greedy in
    ``Q`` (ties to the lowest action).
    """
    P = _dynamics(P)
    gamma = check_gamma(gamma)
    if gamma >= 1.0:
        raise ValueError(f"gamma must be below 1 for an eigenpurpose, got {gamma!r}")
    n, n_actions, _ = P.shape
    e = np.asarray(e, float)
    if e.shape != (n,) or not np.all(np.isfinite(e)):
        raise ValueError(f"eigenvector e must be a finite float[{n}], got shape {e.shape}")
    flat = P.reshape(n * n_actions, n)
    R = (flat @ e).reshape(n, n_actions) - e[:, None]
    scale = max(float(np.ptp(e)), 1e-300)
    V = np.zeros(n)
    for _ in range(100_000):
        Q = R + gamma * (flat @ V).reshape(n, n_actions)
        new = np.maximum(Q.max(axis=1), 0.0)
        delta = float(np.max(np.abs(new - V)))
        V = new
        if delta <= tol * scale:
            break
    Q = R + gamma * (flat @ V).reshape(n, n_actions)
    stop = Q.max(axis=1) <= 1e-9 * scale
    actions = np.where(stop, -1, np.argmax(Q, axis=1))
    return TabularOption(name, ~stop, actions, stop.astype(float))


def _eigenpurpose_options(P: np.ndarray, vectors: np.ndarray, gamma: float, prefix: str) -> list[TabularOption]:
    return [eigenpurpose_option(P, sign * vectors[:, i], gamma, f"{prefix} {i + 1}{'+' if sign > 0 else '-'}")
            for i in range(vectors.shape[1]) for sign in (1.0, -1.0)]


def eigenoptions(dynamics: Dynamics, world: World, k: int = 4, gamma: float = 0.9) -> list[TabularOption]:
    """``2k`` eigenoptions: for each of the first ``k`` non-trivial eigenvectors ``e`` of
    ``L = I − D^{-1/2} W D^{-1/2}`` and both signs, :func:`eigenpurpose_option` of ``±e``.

    The eigenvectors are proto-value functions (Mahadevan & Maggioni 2007, "Proto-value
    Functions: A Laplacian Framework for Learning Representation and Control in Markov
    Decision Processes"): the smoothest functions on the graph, minimising the Dirichlet
    energy ``fᵀ L f = Σ_{s~s'} W[s, s'] (f(s)/√d_s − f(s')/√d_s')²`` subject to ``‖f‖ = 1`` and
    orthogonality to the previous ones (Rayleigh–Ritz: the eigenvectors of ``L`` by
    ascending eigenvalue).  The first, ``D^{1/2} 1`` (constant on a regular graph, eigenvalue
    0), is skipped; the next ones vary slowly inside rooms and fast across doors, so
    climbing one crosses the map along its main axis of diffusion.  Options are returned
    ``"eigenoption 1+"``, ``"eigenoption 1-"``, ``"eigenoption 2+"``, …
    """
    P = _dynamics(dynamics)
    k = check_count(k, "k", optional=False)
    W = adjacency(world, P.shape[0])
    _check_connected(W)
    if k >= P.shape[0]:
        raise ValueError(f"k must be below the number of states {P.shape[0]}, got {k}")
    _, E = laplacian_eigenvectors(W)
    return _eigenpurpose_options(P, E[:, 1:k + 1], gamma, "eigenoption")


# ---------------------------------------------------------------- covering options
def algebraic_connectivity(W: np.ndarray) -> float:
    """``λ₂``, the second-smallest eigenvalue of ``L = D − W`` (0 iff the graph is disconnected)."""
    return float(np.linalg.eigvalsh(laplacian(W, normalized=False))[1])


def covering_edges(W: np.ndarray, k: int) -> tuple[list[tuple[int, int]], np.ndarray]:
    """The ``k`` edges of covering options and ``λ₂`` before and after each: ``(edges, λ₂[k + 1])``.

    Repeat ``k`` times (Jinnai et al. 2019): ``f`` = Fiedler vector (eigenvector
    of the second-smallest eigenvalue of ``L = D − W``); join ``u = argmin f`` and
    ``v = argmax f`` (lowest index among ties) by adding 1 to ``W[u, v]`` and ``W[v, u]``.
    ``L`` grows by the positive semi-definite ``(e_u − e_v)(e_u − e_v)ᵀ``, so by Weyl's
    inequality ``λ₂`` never decreases; it rises strictly when ``λ₂`` is simple, because
    ``f_u ≠ f_v``.  A larger ``λ₂`` bounds the random walk's cover time lower
    (Broder & Karlin 1989, "Bounds on the cover time").
    """
    k = check_count(k, "k", optional=False)
    W = np.array(W, float)
    _check_connected(W)
    edges = []
    lam = []
    for _ in range(k):
        values, vectors = np.linalg.eigh(laplacian(W, normalized=False))
        lam.append(float(values[1]))
        f = _fix_signs(vectors[:, 1:2])[:, 0]
        u, v = int(np.argmin(f)), int(np.argmax(f))
        edges.append((u, v))
        W[u, v] += 1.0
        W[v, u] += 1.0
    lam.append(algebraic_connectivity(W))
    return edges, np.asarray(lam)


def point_option(P: np.ndarray, source: int, target: int, name: str | None = None) -> TabularOption:
    """Initiation ``{source}``, termination ``{target}``, policy minimising expected steps to ``target``.

    The policy is that of the stochastic shortest path to ``target`` under ``P``
    (:func:`options.models.min_expected_steps`; the shortest path when ``P`` is
    deterministic), defined in every state so slips never leave it without an action.
    """
    P = _dynamics(P)
    n = P.shape[0]
    for what, s in (("source", source), ("target", target)):
        if not isinstance(s, (int, np.integer)) or isinstance(s, bool) or not 0 <= s < n:
            raise ValueError(f"{what} must be a state in [0, {n}), got {s!r}")
    if source == target:
        raise ValueError(f"source and target must differ, got {source}")
    P_goal = P.copy()
    P_goal[target] = 0.0
    P_goal[target, :, target] = 1.0
    terminal = np.zeros(n, bool)
    terminal[target] = True
    steps = min_expected_steps(TabularMDP(P_goal, np.zeros(P.shape[:2]), terminal))
    actions = np.argmin(np.einsum("sat,t->sa", P_goal, steps), axis=1)
    actions[target] = -1
    init = np.zeros(n, bool)
    init[source] = True
    return TabularOption(name or f"covering {source} -> {target}", init, actions, terminal.astype(float))


def covering_options(dynamics: Dynamics, world: World, k: int = 4, both_ways: bool = True) -> list[TabularOption]:
    """Point options along the ``k`` edges of :func:`covering_edges` (Jinnai et al. 2019).

    The added edge is undirected, so by default each edge ``(u, v)`` gives two options,
    ``u → v`` and ``v → u``; ``both_ways=False`` keeps ``argmin f → argmax f`` only.
    """
    P = _dynamics(dynamics)
    edges, _ = covering_edges(adjacency(world, P.shape[0]), k)
    pairs = [p for u, v in edges for p in (((u, v), (v, u)) if both_ways else ((u, v),))]
    return [point_option(P, u, v) for u, v in pairs]


# ---------------------------------------------------------------- successor representation
def successor_representation(samples: Samples, n_states: int, gamma: float = 0.9, alpha: float = 1.0,
                             power: float = 0.7, passes: int = 1) -> np.ndarray:
    """TD(0) estimate of the successor representation ``Ψ[s, s'] = E[Σ_t γ^t 1{s_t = s'} | s_0 = s]``.

    For each sampled move ``s → s'`` (Dayan 1993, "Improving generalization for temporal
    difference learning: the successor representation")::

        Ψ[s] ← Ψ[s] + α_n (1_s + γ Ψ[s'] − Ψ[s]),     α_n = alpha · n(s)^(−power)

    with ``n(s)`` the visits of ``s`` so far, and no bootstrap after a terminated
    transition.  No model is used; under the sampling policy ``π`` the fixed point is
    ``Ψ = (I − γ P_π)^{-1}``.  ``passes`` sweeps the samples that many times.
    """
    n_states = check_count(n_states, "n_states", optional=False)
    passes = check_count(passes, "passes", optional=False)
    gamma = check_gamma(gamma)
    if gamma >= 1.0:
        raise ValueError(f"gamma must be below 1 for a successor representation, got {gamma!r}")
    if not alpha > 0 or not 0 <= power <= 1:
        raise ValueError(f"alpha must be positive and power in [0, 1], got alpha={alpha!r}, power={power!r}")
    s_arr, t_arr = _pair_arrays(samples, "samples")
    if min(s_arr.min(), t_arr.min()) < 0 or max(s_arr.max(), t_arr.max()) >= n_states:
        raise ValueError(f"samples: states must lie in [0, {n_states})")
    items = list(samples)
    cont = [0.0 if isinstance(x, Transition) and x.terminated else gamma for x in items]
    psi = np.zeros((n_states, n_states))
    visits = np.zeros(n_states)
    for _ in range(passes):
        for s, t, g in zip(s_arr.tolist(), t_arr.tolist(), cont):
            visits[s] += 1.0
            step = alpha * visits[s] ** -power
            target = g * psi[t]
            target[s] += 1.0
            psi[s] += step * (target - psi[s])
    return psi


def sr_eigenvectors(psi: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``(μ, E)``: eigenvalues 2 … k+1 (descending) of ``(Ψ + Ψᵀ)/2`` and their unit eigenvectors as columns.

    When ``P_π`` is symmetric (a uniform random walk on a grid whose bumps stay in place),
    ``Ψ = (I − γ P_π)^{-1}`` is symmetric and shares the eigenvectors of ``P_π`` with
    eigenvalues ``1 / (1 − γ ν)``: the top ones of ``Ψ`` are the smoothest of ``P_π``, the
    proto-value functions of the combinatorial Laplacian ``I − P_π`` (Machado et al. 2018;
    Stachenfeld, Botvinick & Gershman 2017, "The hippocampus as a predictive map").  The first
    (constant when ``P_π`` is doubly stochastic) is skipped.  Symmetrising removes the
    estimate's asymmetric noise.
    """
    psi = np.asarray(psi, float)
    if psi.ndim != 2 or psi.shape[0] != psi.shape[1] or not np.all(np.isfinite(psi)):
        raise ValueError(f"psi must be a finite square matrix, got shape {psi.shape}")
    k = check_count(k, "k", optional=False)
    if k >= psi.shape[0]:
        raise ValueError(f"k must be below the number of states {psi.shape[0]}, got {k}")
    values, vectors = np.linalg.eigh((psi + psi.T) / 2.0)
    order = np.argsort(-values, kind="stable")[1:k + 1]
    return values[order], _fix_signs(vectors[:, order])


def sr_options(dynamics: Dynamics, samples: Samples, k: int = 4, gamma: float = 0.9, sr_gamma: float = 0.9,
               alpha: float = 1.0, power: float = 0.7) -> list[TabularOption]:
    """``2k`` eigenoptions whose eigenpurposes are the top eigenvectors of the SR learned by TD from ``samples``.

    :func:`successor_representation` (discount ``sr_gamma``) → :func:`sr_eigenvectors` →
    :func:`eigenpurpose_option` for ``±e`` on ``dynamics`` (discount ``gamma``), named
    ``"sr eigenoption 1+"``, …  Pass the samples as ``dynamics`` too to plan on their empirical model.
    """
    P = _dynamics(dynamics)
    psi = successor_representation(samples, P.shape[0], sr_gamma, alpha, power)
    _, E = sr_eigenvectors(psi, k)
    return _eigenpurpose_options(P, E, gamma, "sr eigenoption")


# ---------------------------------------------------------------- betweenness
def betweenness_options(dynamics: Dynamics, world: World, k: int = 4, suppress: int = 2,
                        subgoal_gamma: float = 0.95, exclude: Iterable[int] = ()) -> list[TabularOption]:
    """Subgoal options of the ``k`` betweenness bottlenecks (:func:`options.graph.discover_options`)."""
    P = _dynamics(dynamics)
    k = check_count(k, "k", optional=False)
    W = adjacency(world, P.shape[0])
    graph = nx.Graph()
    graph.add_nodes_from(range(P.shape[0]))
    graph.add_edges_from(map(tuple, np.argwhere(np.triu(W) > 0).tolist()))
    return discover_options(P, graph, k, suppress, subgoal_gamma, exclude)[1]


# ---------------------------------------------------------------- initiation and cover time
def expected_durations(dynamics: Dynamics, option: TabularOption) -> np.ndarray:
    """``d[s]``: expected primitive steps until ``option`` stops when started in ``s`` (``inf`` if never).

    ``d = 1 + P_π C d`` with ``C = diag(1 − β)`` (the option's model with reward 1 per step and
    γ = 1, Sutton, Precup & Singh 1999, eq. 6), solved over the states from which the option
    stops with probability 1; ``inf`` where it may run forever or reach a state with no action
    (its own target, for a point option).
    """
    P = _dynamics(dynamics)
    if not isinstance(option, TabularOption):
        raise TypeError(f"option must be a TabularOption, got {type(option).__name__}")
    n = P.shape[0]
    if option.n_states != n:
        raise ValueError(f"option {option.name!r} has {option.n_states} states, the dynamics {n}")
    pi = option.action_probs(P.shape[1])
    M = np.einsum("sa,sat->st", pi, P) * (1.0 - option.beta)[None, :]
    stuck = pi.sum(axis=1) == 0                            # no action: the option cannot run on
    M[stuck] = 0.0
    ends = (1.0 - M.sum(axis=1) > 1e-12) & ~stuck
    edge = M > 1e-15
    doomed = ~_closure(ends, edge)                         # states that can never stop
    finite = ~_closure(doomed, edge)                       # states that never risk a doomed one
    d = np.full(n, np.inf)
    idx = np.flatnonzero(finite)
    d[idx] = np.linalg.solve(np.eye(idx.size) - M[np.ix_(idx, idx)], np.ones(idx.size))
    return d


def _closure(seed: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """``seed`` and every state with a path of ``edge[s, s']`` steps into it."""
    out = seed.copy()
    while True:
        grown = out | edge[:, out].any(axis=1)
        if (grown == out).all():
            return out
        out = grown


def limit_initiation(options: Sequence[TabularOption], dynamics: Dynamics, radius: float) -> list[TabularOption]:
    """The options with initiation ``I_o ∩ {s : d_o(s) ≤ radius}`` (:func:`expected_durations`);
    an option left with no state to start in is dropped.  Policies and terminations are kept."""
    if isinstance(radius, bool) or not isinstance(radius, (int, float, np.integer, np.floating)) or not radius >= 1:
        raise ValueError(f"radius must be a number of steps ≥ 1, got {radius!r}")
    out = []
    for o in options:
        init = o.init & (expected_durations(dynamics, o) <= radius)
        if init.any():
            out.append(TabularOption(o.name, init, o.actions, o.beta))
    return out


def hitting_times(W: np.ndarray) -> np.ndarray:
    """``H[i, j]``: expected steps of the random walk ``P = D^{-1} W`` from ``i`` to first reach ``j``.

    For a connected graph the walk is reversible with ``π_j = d_j / Σ d``; with the fundamental
    matrix ``Z = (I − P + 1 πᵀ)^{-1}``, ``H[i, j] = (Z[j, j] − Z[i, j]) / π_j`` (Kemeny & Snell
    1960, "Finite Markov Chains"; Aldous & Fill, "Reversible Markov Chains and Random Walks on
    Graphs", ch. 2) — one inversion for all pairs.
    """
    W = np.asarray(W, float)
    if W.ndim != 2 or W.shape[0] != W.shape[1] or not np.allclose(W, W.T) or np.any(W < 0):
        raise ValueError(f"W must be a symmetric non-negative square matrix, got shape {W.shape}")
    _check_connected(W)
    d = W.sum(axis=1)
    pi = d / d.sum()
    n = len(d)
    Z = np.linalg.inv(np.eye(n) - W / d[:, None] + np.outer(np.ones(n), pi))
    H = (np.diag(Z)[None, :] - Z) / pi[None, :]
    np.fill_diagonal(H, 0.0)
    return H


def cover_statistics(W: np.ndarray) -> dict[str, float]:
    """``{"mean_hitting_time", "max_hitting_time", "cover_time_bound"}`` of the random walk on ``W``.

    The mean of :func:`hitting_times` over ordered pairs ``i ≠ j``, its maximum ``h_max``, and
    Matthews' bound on the expected cover time from any start, ``h_max · (1 + 1/2 + … + 1/(n−1))``
    (Matthews 1988, "Covering problems for Markov chains").  Covering options are scored on the
    graph they add edges to (:func:`covering_edges`): ``W`` plus one edge per option pair.
    """
    H = hitting_times(W)
    n = H.shape[0]
    off = ~np.eye(n, dtype=bool)
    h_max = float(H[off].max()) if n > 1 else 0.0
    return {"mean_hitting_time": float(H[off].mean()) if n > 1 else 0.0, "max_hitting_time": h_max,
            "cover_time_bound": h_max * float(np.sum(1.0 / np.arange(1, n)))}


# ---------------------------------------------------------------- registry
METHODS: dict[str, Callable[..., list[TabularOption]]] = {
    "betweenness": betweenness_options,
    "eigenoptions": eigenoptions,
    "covering": covering_options,
    "sr": sr_options,
}
"""Every discovery method by name; each is called ``method(dynamics, world, k, **kwargs)``
(``world`` must be samples for ``"sr"``)."""


def discover(method: str, dynamics: Dynamics, world: World, k: int = 4, *, radius: float | None = None,
             **kwargs: Any) -> list[TabularOption]:
    """Options of the discovery ``method`` (a key of :data:`METHODS`); with ``radius``, each starts
    only within ``radius`` expected steps of where it stops (:func:`limit_initiation`)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    options = METHODS[method](dynamics, world, k, **kwargs)
    return options if radius is None else limit_initiation(options, dynamics, radius)
