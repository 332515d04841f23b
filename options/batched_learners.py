"""Tabular learners over many runs at once: SMDP Q-learning, SMDP SARSA and intra-option Q-learning.

A *run* is one learner with its own seed on a :class:`~worlds.grid.GridWorld` with its own
tabular options (runs may differ in goal, option set and seed).  All runs are stepped in
lockstep with numpy: one iteration of the loop is one primitive step of every unfinished
run.  Runs whose option ended choose the next one; runs whose episode ended start the next
one from the start cell; a run that has finished its episodes leaves the batch.  The
updates are those of :mod:`options.learners` and :mod:`options.intra` (Sutton, Precup &
Singh 1999, "Between MDPs and semi-MDPs: a framework for temporal abstraction in
reinforcement learning"; Bradtke & Duff 1995, "Reinforcement learning methods for
continuous-time Markov decision problems")::

    SMDP Q-learning  Q(s, o) ← Q(s, o) + α [ R + γ^k max_{o' ∈ O(s')} Q(s', o') − Q(s, o) ]
    SMDP SARSA       Q(s, o) ← Q(s, o) + α [ R + γ^k Q(s', o') − Q(s, o) ]
    intra-option     Q(s, o) ← Q(s, o) + α [ r + γ U(s', o) − Q(s, o) ]   for every o with π_o(s) = a,
                     U(s', o) = (1 − β_o(s')) Q(s', o) + β_o(s') max_{o' ∈ O(s')} Q(s', o')

with ``R = Σ_{i<k} γ^i r_i`` over the option's ``k`` steps and ``γ^k`` replaced by 0 when
the episode terminated; ε-greedy selection over the initiation mask, greedy ties broken
uniformly at random.

Random draws: the same numbers as the per-run path
(``QLearning``/``SARSA``/``IntraOptionQLearning(..., seed=seed).learn(OptionsEnv(world,
options, gamma, max_steps=...), total_episodes=...)``), run for run and episode for
episode.  Each run has the three generators of that path, seeded by the run's seed:

* exploration ``default_rng(seed)`` (the learner's): per decision one ``random()``
  (when ε > 0), compared with ε; then, when the candidates (all available options when
  exploring, else the greedy ties) number ``c > 1``, one ``integers(c)``.  Both are
  reproduced from the generator's raw 64-bit words: ``random()`` is ``(w >> 11) · 2⁻⁵³``
  and ``integers(c)`` is ``⌊u · c / 2³²⌋`` for a 32-bit half-word ``u``, redrawn while
  ``u · c mod 2³² < (2³² − c) mod c`` (Lemire 2019, "Fast random integer generation in an
  interval"), the unused half kept for the next one, as numpy's PCG64 does;
* slips ``default_rng(seed)`` (the world's, as ``GridWorld.reset(seed=seed)`` seeds it):
  one uniform per primitive step, across episodes;
* terminations ``default_rng([seed, 1])`` (the one ``OptionsEnv.reset`` seeds): one
  uniform per step that ends in a state with ``0 < β_o(s') < 1`` while the option runs.

Lanes are numpy arrays over the unfinished runs; ``Q`` is held option-major, ``[o, run · n + s]``,
so that a maximum over options is one pass over the lanes, with −∞ where an option may not
start (SMDP learners never read those entries; the tables returned hold ``initial`` there).
Ties and ε-draws pick the ``r``-th member of a bit set of options by table (up to 16 options).

Options must be :class:`~options.option.TabularOption` s with deterministic action tables;
every state other than the goal must lie in some option's initiation set (the per-run path
fails only when it reaches such a state), and worlds need a fixed start cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from worlds.validation import declare_fields
from worlds.grid import GridWorld
from worlds.grid_model import slip_thresholds

from .execution import DEFAULT_MAX_OPTION_STEPS, RunawayOptionError
from .option import TabularOption
from .core.checks import check_count, check_gamma, check_natural

__all__ = ["BATCHED_LEARNERS", "BatchedConfig", "TabularRun", "BatchedResult", "learn_runs", "learn_seeds"]

BATCHED_LEARNERS = ("q-learning", "sarsa", "intra-option")
"""The learners :func:`learn_runs` runs."""

_WORDS = 4096       # raw words of the exploration generators kept per run
_SLIPS = 4096       # slip offsets drawn per run at a time
_M32 = np.uint64(0xFFFFFFFF)
_SAFETY_EVERY = 1024


@declare_fields()
@dataclass(frozen=True)
class BatchedConfig:
    """Settings shared by every run of :func:`learn_runs`."""

    learner: str = "q-learning"
    """``"q-learning"`` (SMDP), ``"sarsa"`` (SMDP) or ``"intra-option"`` (intra-option Q-learning)."""
    episodes: int = 1000
    """Episodes per run."""
    gamma: float = 0.9
    """Discount γ."""
    alpha: float = 0.125
    """Step size α, in (0, 1]."""
    epsilon: float = 0.1
    """Exploration ε, in [0, 1]."""
    initial: float = 0.0
    """Initial value of every ``Q(s, o)``."""
    max_steps: int | None = None
    """Primitive steps after which an episode is truncated (``OptionsEnv``'s ``max_steps``)."""

    def __post_init__(self):
        if self.learner not in BATCHED_LEARNERS:
            raise ValueError(f"learner must be one of {list(BATCHED_LEARNERS)}, got {self.learner!r}")
        check_count(self.episodes, "episodes", optional=False)
        check_gamma(self.gamma)
        check_count(self.max_steps, "max_steps")
        if not (_real(self.alpha) and 0.0 < self.alpha <= 1.0):
            raise ValueError(f"alpha must lie in (0, 1], got {self.alpha!r}")
        if not (_real(self.epsilon) and 0.0 <= self.epsilon <= 1.0):
            raise ValueError(f"epsilon must lie in [0, 1], got {self.epsilon!r}")


def _real(x) -> bool:
    """A Python or numpy real number, not a bool."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


@dataclass(frozen=True)
class TabularRun:
    """One run: a world, its tabular options and the seed of its three generators."""

    world: GridWorld
    options: Sequence[TabularOption]
    seed: int


@dataclass
class BatchedResult:
    """What :func:`learn_runs` returns."""

    steps: np.ndarray
    """int64 ``[n_runs, episodes]``: primitive steps of every episode."""
    q: list[np.ndarray]
    """Per run, its final table ``Q[n_states, n_options]``."""


def learn_seeds(world: GridWorld, options: Sequence[TabularOption], seeds: int | Sequence[int],
                config: BatchedConfig | None = None, first_seed: int = 0) -> BatchedResult:
    """:func:`learn_runs` over one world and option set: ``seeds`` seeds from ``first_seed``, or a list of seeds."""
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ValueError(f"seeds must be a positive number of seeds, got {seeds!r}")
        seeds = range(int(first_seed), int(first_seed) + int(seeds))
    return learn_runs([TabularRun(world, options, s) for s in seeds], config)


def learn_runs(runs: Sequence[TabularRun], config: BatchedConfig | None = None) -> BatchedResult:
    """Learn every run of ``runs`` together (module docstring); steps per episode and final tables."""
    config = config or BatchedConfig()
    if not isinstance(config, BatchedConfig):
        raise TypeError(f"config must be a BatchedConfig, got a {type(config).__name__}")
    runs = list(runs)
    if not runs:
        raise ValueError("runs is empty: give at least one TabularRun")
    batch = _Batch(runs, config)
    batch.run()
    return BatchedResult(batch.out[:, :config.episodes].copy(), [batch.table(i, r) for i, r in enumerate(runs)])


def _check_run(i: int, run: TabularRun) -> None:
    if not isinstance(run, TabularRun):
        raise TypeError(f"runs[{i}] is a {type(run).__name__}, not a TabularRun")
    w = run.world
    if not isinstance(w, GridWorld):
        raise TypeError(f"runs[{i}].world is a {type(w).__name__}, not a worlds.grid.GridWorld")
    if w.start is None:
        raise ValueError(f"runs[{i}].world has start=None: batched runs need a fixed start cell")
    check_natural(run.seed, f"runs[{i}].seed")
    if len(run.options) == 0:
        raise ValueError(f"runs[{i}].options is empty")
    n = w.n_cells
    for j, o in enumerate(run.options):
        if not isinstance(o, TabularOption):
            raise TypeError(f"runs[{i}].options[{j}] is a {type(o).__name__}, not a TabularOption")
        if o.actions is None:
            raise ValueError(f"runs[{i}].options[{j}] ({o.name!r}) has a stochastic policy; "
                             "batched runs need deterministic action tables")
        if o.n_states != n:
            raise ValueError(f"runs[{i}].options[{j}] ({o.name!r}) has tables of shape ({o.n_states},), "
                             f"the world has {n} states")
        acts = (o.init | (o.beta < 1.0)) & (np.arange(n) != w.goal)
        bad = np.flatnonzero(acts & ((o.actions < 0) | (o.actions > 3)))
        if bad.size:
            raise ValueError(f"runs[{i}].options[{j}] ({o.name!r}) has no action 0..3 in state {int(bad[0])}, "
                             "where it may start or continue")
    covered = np.any(np.stack([o.init for o in run.options]), axis=0)
    covered[w.goal] = True
    if not covered.all():
        raise ValueError(f"runs[{i}]: no option may start in state {int(np.flatnonzero(~covered)[0])}")


class _Batch:
    """Tables of every run and the state of the unfinished ones (lane arrays, compacted as runs finish)."""

    def __init__(self, runs: list[TabularRun], config: BatchedConfig):
        for i, r in enumerate(runs):
            _check_run(i, r)
        self.config = config
        L = len(runs)
        n = max(r.world.n_cells for r in runs)
        O = max(len(r.options) for r in runs)
        self.n, self.O, self.E = n, O, config.episodes
        self.gamma = float(config.gamma)
        big = np.iinfo(np.int64).max // 4
        nxt = np.zeros((L, O, n, 4), np.int64)
        act = np.zeros((L, O, n), np.int64)
        valid = np.zeros((L, O, n), bool)
        beta = np.ones((L, O, n))
        init = np.zeros((L, n, O), bool)
        reward = np.zeros((L, n))
        limit = np.full(L, big, np.int64)
        self.time_limit = np.full((L, O), big, np.int64)
        self.thresholds = np.zeros((L, 3))
        turned = (np.arange(4)[:, None] + np.arange(4)[None, :]) % 4          # [a, k] → executed move
        for i, r in enumerate(runs):
            w, m = r.world, r.world.n_cells
            succ = np.array(w.next_state, np.int64)
            succ[w.goal] = w.goal
            for j, o in enumerate(r.options):
                valid[i, j, :m] = (o.actions >= 0) & (o.actions <= 3)
                a = np.where(valid[i, j, :m], o.actions, 0)
                act[i, j, :m] = a
                nxt[i, j, :m] = succ[np.arange(m)[:, None], turned[a]]
                beta[i, j, :m] = o.beta
                init[i, :m, j] = o.init
                if o.time_limit is not None:
                    self.time_limit[i, j] = o.time_limit
            reward[i, :m] = w.step_reward
            reward[i, w.goal] = w.goal_reward
            for cap in (config.max_steps, w.max_episode_steps):
                if cap is not None:
                    limit[i] = min(limit[i], cap)
            self.thresholds[i] = slip_thresholds(w.slip)
        if config.learner == "intra-option" and (self.time_limit[self.time_limit < big] > 1).any():
            raise ValueError("intra-option learning needs Markov options: an option has a time limit above 1")
        self.has_time_limit = bool((self.time_limit < big).any())
        self.frac = bool(((beta > 0) & (beta < 1)).any())
        self.NXT = nxt.reshape(-1)
        self.ACT = act.reshape(-1)
        self.STOP = (beta >= 1.0).reshape(-1)
        self.BETA = beta.reshape(-1)
        # option-major tables [o, l·n + s]: a reduction over options is then one numpy pass over lanes
        self.LN = L * n
        self.INIT_T = init.transpose(2, 0, 1).reshape(O, L * n).copy()
        self.ANY = self.INIT_T.any(axis=0)
        self.BETA_T = beta.transpose(1, 0, 2).reshape(O, L * n).copy()
        self.REW = reward.reshape(-1)
        self.GR = np.array([r.world.goal_reward for r in runs], float)
        self.goal_only = bool(all(r.world.step_reward == 0.0 and r.world.goal_reward >= 0.0 for r in runs)
                              and config.initial >= 0.0)
        # SMDP learners read Q only where an option may start: the other entries hold −∞ and stay there
        self.masked = config.learner != "intra-option"
        self.QT = np.full((O, L * n), float(config.initial))
        if self.masked:
            self.QT[~self.INIT_T] = -np.inf
        self.Qf = self.QT.reshape(-1)
        self.INITf = self.INIT_T.reshape(-1)
        self.BETAf = self.BETA_T.reshape(-1)
        self.OFF = (np.arange(O) * (L * n))[:, None]                          # row offsets of the flat [o, l·n + s]
        if config.learner == "intra-option":                                  # options consistent with (s, a)
            cons = act[:, :, :, None] == np.arange(4)                        # [l, o, s, a]
            self.CONS_T = (cons & valid[:, :, :, None]).transpose(1, 0, 2, 3).reshape(O, L * n * 4).copy()
        # ε-greedy selection by bit sets of options (up to 16 options): counts and the r-th member by table
        self.bitsets = O <= 16
        if self.bitsets:
            sets = np.arange(2 ** O)
            members = (sets[:, None] >> np.arange(O)) & 1                     # [set, o]
            self.POP = np.repeat(members.sum(axis=1).astype(np.uint64), O)     # [O · set + r]: size of the set
            rank = np.cumsum(members, axis=1) - 1                             # rank of member o in its set
            sel = np.zeros((2 ** O, O), np.int64)
            rows, cols = np.nonzero(members)
            sel[rows, rank[rows, cols]] = cols
            self.SEL = sel.reshape(-1)                                        # [O · set + r]: its r-th member
            self.MULTI = self.POP > 1
            self.POW2 = 2.0 ** np.arange(O) * O                               # O · Σ_o 2^o [o ∈ set]
            self.INIT_BITS = (self.POW2 @ self.INIT_T.view(np.uint8)).astype(np.int64)
        # generators: exploration words, slips, terminations
        seeds = [int(r.seed) for r in runs]
        self.explore_gen = [np.random.default_rng(s) for s in seeds]
        self.slip_gen = [np.random.default_rng(s) for s in seeds]
        self.term_gen = [np.random.default_rng([s, 1]) for s in seeds]
        self.raw = np.zeros((L, _WORDS), np.uint64)
        self.rawf = self.raw.reshape(-1)
        for i, g in enumerate(self.explore_gen):
            self.raw[i] = g.bit_generator.random_raw(_WORDS)
        eps = float(config.epsilon)
        self.eps_T = np.uint64(np.ceil(eps * 2.0 ** 53))       # random() < ε  ⇔  (w >> 11) < ⌈ε · 2⁵³⌉
        self.term_u = np.zeros((L, _SLIPS)) if self.frac else None
        if self.frac:
            for i, g in enumerate(self.term_gen):
                self.term_u[i] = g.random(_SLIPS)
        # lane arrays (one entry per unfinished run)
        ids = np.arange(L)
        self.lane = ids
        self.lane_n = ids * n
        self.lane_On = ids * (O * n)
        self.lane_O = ids * O
        self.laneE = ids * (self.E + 1)
        self.rawbase = ids * _WORDS
        self.goal = np.array([r.world.goal for r in runs], np.int64)
        self.start = np.array([r.world.start for r in runs], np.int64)
        self.limit = limit
        self.s = self.start.copy()
        self.o = np.zeros(L, np.int64)
        self.obase = self.lane_On.copy()
        self.sa0 = np.zeros(L, np.int64)
        self.ret = np.zeros(L)
        self.g = np.ones(L)
        self.ostart = np.zeros(L, np.int64)
        self.ep = np.zeros(L, np.int64)
        self.epi = np.zeros(L, np.int64)
        self.p = np.zeros(L, np.int64)
        self.tp = np.zeros(L, np.int64)
        self.buf = np.zeros(L, np.uint64)
        self.bufv = np.zeros(L, bool)
        self.pending = np.zeros(L, bool)
        self.pend_rn = np.zeros(L, np.int64)
        self.out = np.zeros((L, self.E + 1), np.int64)
        self.outf = self.out.reshape(-1)
        self._lane_fields = ("lane", "lane_n", "lane_On", "lane_O", "laneE", "rawbase", "goal", "start", "limit",
                             "s", "o", "obase", "sa0", "ret", "g", "ostart", "ep", "epi", "p", "tp", "buf", "bufv",
                             "pending", "pend_rn", "GR")
        self.decides_left = 0
        self._refill_words()

    def table(self, i: int, run: TabularRun) -> np.ndarray:
        """Run ``i``'s ``Q[n_states, n_options]`` (entries never read hold ``initial``)."""
        m = run.world.n_cells
        q = self.QT[:len(run.options), i * self.n:i * self.n + m].T.copy()
        q[np.isneginf(q)] = self.config.initial
        return q

    # ------------------------------------------------------------------ generators
    def _refill_words(self) -> None:
        """Shift each run's unread exploration words to the front and draw new ones behind them."""
        for j, i in enumerate(self.lane.tolist()):
            used = int(self.p[j])
            if used:
                row = self.raw[i]
                row[:_WORDS - used] = row[used:]
                row[_WORDS - used:] = self.explore_gen[i].bit_generator.random_raw(used)
        self.p[:] = 0
        self.decides_left = (_WORDS - 8) // 2      # a decision reads at most two words (rejections: see _reject)

    def _slip_block(self) -> np.ndarray:
        """``[_SLIPS, lanes]`` slip offsets ``k = Σ [u ≥ t_i]`` from each run's world generator."""
        u = np.stack([self.slip_gen[i].random(_SLIPS) for i in self.lane.tolist()], axis=1)
        t = self.thresholds[self.lane]
        return ((u >= t[:, 0]).astype(np.int64) + (u >= t[:, 1]) + (u >= t[:, 2]))

    def _word(self, j: int) -> int:
        """The next raw word of lane ``j``'s exploration generator (refilling its row if needed)."""
        if self.p[j] >= _WORDS:
            i = int(self.lane[j])
            self.raw[i] = self.explore_gen[i].bit_generator.random_raw(_WORDS)
            self.p[j] = 0
        w = int(self.rawf[self.rawbase[j] + self.p[j]])
        self.p[j] += 1
        return w

    def _reject(self, m: np.ndarray, cnt: np.ndarray, draw: np.ndarray) -> np.ndarray:
        """Redo Lemire's rejection for the lanes whose first 32-bit draw fell below the threshold."""
        thr = (2 ** 32 - cnt.astype(np.int64)) % np.maximum(cnt.astype(np.int64), 1)
        for j in np.flatnonzero(draw & ((m & _M32).astype(np.int64) < thr)).tolist():
            k, t = int(cnt[j]), int(thr[j])
            while int(m[j]) & 0xFFFFFFFF < t:
                if self.bufv[j]:
                    u = int(self.buf[j])
                    self.bufv[j] = False
                else:
                    w = self._word(j)
                    u = w & 0xFFFFFFFF
                    self.buf[j] = np.uint64(w >> 32)
                    self.bufv[j] = True
                m[j] = np.uint64(u * k)
        return m

    def _decide(self, need: np.ndarray, s: np.ndarray) -> np.ndarray:
        """ε-greedy options in states ``s`` for the lanes in ``need`` (draws of the module docstring)."""
        if self.decides_left <= 0:
            self._refill_words()
        self.decides_left -= 1
        rix = self.lane_n + s
        at = rix + self.OFF                                                   # [o, lanes] into the flat tables
        rows = self.Qf.take(at)
        if not self.masked:
            rows = np.where(self.INITf.take(at), rows, -np.inf)
        best = rows == np.maximum.reduce(rows, axis=0)
        explore = None
        if self.config.epsilon > 0:
            explore = (self.rawf.take(self.rawbase + self.p) >> np.uint64(11)) < self.eps_T
            self.p += need
        if self.bitsets:
            bits = (self.POW2 @ best.view(np.uint8)).astype(np.int64)
            if explore is not None:
                bits = np.where(explore, self.INIT_BITS.take(rix), bits)
            cnt = self.POP.take(bits)
            draw = need & self.MULTI.take(bits)
        else:
            cand = best if explore is None else np.where(explore, self.INITf.take(at), best)
            cnt = cand.sum(axis=0, dtype=np.uint64)
            draw = need & (cnt > 1)
        w = self.rawf.take(self.rawbase + self.p)
        fresh = draw > self.bufv                                             # no half-word left: a new word
        u = w & _M32
        np.copyto(u, self.buf, where=self.bufv)
        np.copyto(self.buf, w >> np.uint64(32), where=fresh)
        self.p += fresh
        self.bufv ^= draw
        m = u * cnt
        if np.count_nonzero((m & _M32) < cnt):
            m = self._reject(m, cnt, draw)
        r = (m >> np.uint64(32)).view(np.int64)
        if self.bitsets:
            return self.SEL.take(bits + r)
        return (cand.cumsum(axis=0) <= r).sum(axis=0)

    # ------------------------------------------------------------------ the loop
    def run(self) -> None:
        """The lockstep loop: decide where needed, one primitive step of every lane, update, next episodes."""
        with np.errstate(invalid="ignore"):       # 0 · (−∞) where γ^k underflows next to a state without options
            self._loop()

    def _loop(self) -> None:
        cfg = self.config
        alpha, gamma = float(cfg.alpha), self.gamma
        learner = cfg.learner
        n, LN, E = self.n, self.LN, self.E
        # rewards only on reaching the goal, none negative: R = γ^(k−1) r_goal if the option reached it, else 0
        fast = learner != "intra-option" and self.goal_only
        slips, t = self._slip_block(), 0
        need = np.ones(len(self.lane), bool)
        steps = trunc_next = fin_next = 0
        while len(self.lane):
            if t == _SLIPS:
                slips, t = self._slip_block(), 0
            if np.count_nonzero(need):
                choice = self._decide(need, self.s)
                if learner == "sarsa" and np.count_nonzero(self.pending):   # o' chosen, then the update
                    nv = self.g * self.Qf.take(choice * LN + self.pend_rn)
                    target = nv if fast else self.ret + nv
                    old = self.Qf.take(self.sa0)
                    self.Qf[self.sa0] = np.where(self.pending, old + alpha * (target - old), old)
                if self.has_time_limit:
                    np.copyto(self.o, choice, where=need)
                np.copyto(self.obase, self.lane_On + choice * n, where=need)
                np.copyto(self.sa0, choice * LN + self.lane_n + self.s, where=need)
                if not fast:
                    np.copyto(self.ret, 0.0, where=need)
                np.copyto(self.g, 1.0, where=need)
                np.copyto(self.ostart, steps, where=need)
            s = self.s
            os_ = self.obase + s
            nxt = self.NXT.take(os_ * 4 + slips[t])
            t += 1
            rn = self.lane_n + nxt
            g_before = self.g
            self.g = g_before * gamma
            if not fast:
                r = self.REW.take(rn)
                self.ret += g_before * r
            self.ep += 1
            term = nxt == self.goal
            done = term
            if steps >= trunc_next:                 # no episode can reach its step limit before trunc_next
                margin = int((self.limit - self.ep).min())
                if margin <= 0:
                    done = term | (self.ep >= self.limit)
                trunc_next = steps + max(margin, 1)
            end = done | self.STOP.take(self.obase + nxt)
            if self.has_time_limit:
                end |= steps + 1 - self.ostart >= self.time_limit.reshape(-1).take(self.lane_O + self.o)
            if self.frac:
                end |= self._beta_draws(end, nxt)
            if learner == "intra-option":
                self._intra(s, self.ACT[os_], r, rn, term, alpha, gamma)
            elif learner == "q-learning":
                nv = self.g * np.maximum.reduce(self.Qf.take(rn + self.OFF), axis=0)
                if fast:
                    target = np.where(term, g_before * self.GR, nv)
                else:
                    target = self.ret + np.where(term, 0.0, nv)
                old = self.Qf.take(self.sa0)
                self.Qf[self.sa0] = np.where(end, old + alpha * (target - old), old)
            else:
                target = np.where(term, g_before * self.GR, 0.0) if fast else self.ret
                old = self.Qf.take(self.sa0)
                self.Qf[self.sa0] = np.where(done, old + alpha * (target - old), old)
                self.pending = end & ~done
                self.pend_rn = rn
            np.copyto(nxt, self.start, where=done)
            self.s = nxt
            need = end
            self.outf[self.laneE + self.epi] = self.ep
            self.epi += done
            np.copyto(self.ep, 0, where=done)
            steps += 1
            if steps % _SAFETY_EVERY == 0:
                self._check_runaway(steps)
            if steps >= fin_next:                   # a run gains at most one episode per step
                if np.count_nonzero(self.epi == E):
                    keep = self.epi < E
                    self._compact(keep)
                    slips, need = slips[:, keep], need[keep]
                if len(self.lane):
                    fin_next = steps + E - int(self.epi.max())

    def _beta_draws(self, end: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """Stochastic terminations: one uniform per lane that continues into ``0 < β < 1``."""
        b = self.BETA[self.obase + nxt]
        ask = ~end & (b > 0) & (b < 1)
        stop = np.zeros(len(end), bool)
        for j in np.flatnonzero(ask).tolist():
            i = int(self.lane[j])
            if self.tp[j] >= _SLIPS:
                self.term_u[i] = self.term_gen[i].random(_SLIPS)
                self.tp[j] = 0
            stop[j] = self.term_u[i, self.tp[j]] < b[j]
            self.tp[j] += 1
        return stop

    def _intra(self, s, a, r, rn, term, alpha: float, gamma: float) -> None:
        """Intra-option Q-learning from one primitive step of every lane (module docstring)."""
        cons = self.CONS_T.take((self.lane_n + s) * 4 + a, axis=1)
        at = rn + self.OFF
        row = self.Qf.take(at)
        v = np.maximum.reduce(np.where(self.INITf.take(at), row, -np.inf), axis=0)
        v = np.where(self.ANY.take(rn), v, 0.0)
        d = np.where(term, 0.0, gamma)
        target = r + d * (row + self.BETAf.take(at) * (v - row))
        rs = self.lane_n + s
        old = self.QT.take(rs, axis=1)
        self.QT[:, rs] = np.where(cons, old + alpha * (target - old), old)

    def _check_runaway(self, steps: int) -> None:
        """:class:`RunawayOptionError` if an option has run past the safety cap (checked every so often)."""
        ran = steps - self.ostart
        over = np.flatnonzero(ran > DEFAULT_MAX_OPTION_STEPS)
        if over.size:
            j = int(over[0])
            raise RunawayOptionError(
                f"run {int(self.lane[j])}: option {int(self.sa0[j]) // self.LN} ran {int(ran[j])} primitive steps "
                f"without terminating, past the safety cap of {DEFAULT_MAX_OPTION_STEPS}")

    def _compact(self, keep: np.ndarray) -> None:
        for name in self._lane_fields:
            setattr(self, name, getattr(self, name)[keep])
