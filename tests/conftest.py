"""Shared test fixtures: a minimal gymnasium env over an explicit tabular MDP.

It is written here, independently of ``worlds.grid``, so that tests of the
options machinery compare against dynamics they define themselves.
"""

from __future__ import annotations

import os

# Small dense solves (104x104 option models) are ~25x slower with multi-threaded
# OpenBLAS on a busy 2-core machine; one thread per process is faster here.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from options.models import TabularMDP
from worlds.layout import MOVES, Layout

# Property tests: "ci" (the default) keeps the suite within CI's time; run the long search with
# ``python -m pytest --hypothesis-profile=thorough``.  Both are derandomised: same examples every run.
settings.register_profile("ci", max_examples=40, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=2000, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


BANDIT_REWARDS = np.array([1.0, 0.2, -0.5])
"""The reward of each of :class:`Bandit`'s three actions."""


class Bandit(gym.Env):
    """One step, constant observation, reward ``BANDIT_REWARDS[a]``."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float64)
    action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.ones(1), {}

    def step(self, action):
        return np.ones(1), float(BANDIT_REWARDS[int(action)]), True, False, {}


class ConstantBaseline:
    """A baseline with the constant value ``b`` that learns nothing."""

    def __init__(self, b):
        self.b = b

    def value(self, obs):
        return self.b

    def update(self, t):
        pass


class ArrivalEnv(gym.Env):
    """Tabular env: ``s' ~ P[s, a]``, reward ``arrival[s']``; terminates on ``terminal[s']``."""

    def __init__(self, P: np.ndarray, arrival: np.ndarray, terminal: np.ndarray, start: int):
        self.P, self.arrival, self.terminal, self.start = P, arrival, terminal, start
        self.observation_space = gym.spaces.Discrete(P.shape[0])
        self.action_space = gym.spaces.Discrete(P.shape[1])
        self.s = start

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = self.start if options is None else options.get("start", self.start)
        return self.s, {}

    def step(self, a):
        nxt = int(self.np_random.choice(self.P.shape[2], p=self.P[self.s, a]))
        self.s = nxt
        return nxt, float(self.arrival[nxt]), bool(self.terminal[nxt]), False, {}

    def mdp(self) -> TabularMDP:
        R = np.einsum("sat,t->sa", self.P, self.arrival)
        R[self.terminal] = 0.0
        return TabularMDP(self.P, R, self.terminal.copy())


def grid_arrays(layout: Layout, goal, slip: float):
    """``P`` for the four-room move rule (intended 1 − slip, others slip/3, wall = stay), goal absorbing."""
    n = layout.n_cells
    g = layout.index[goal]
    P = np.zeros((n, 4, n))
    for cell, i in layout.index.items():
        for a in range(4):
            if i == g:
                P[i, a, i] = 1.0
                continue
            for b, (dr, dc) in enumerate(MOVES):
                p = 1.0 - slip if a == b else slip / 3.0
                P[i, a, layout.index.get((cell[0] + dr, cell[1] + dc), i)] += p
    arrival = np.zeros(n)
    arrival[g] = 1.0
    terminal = np.zeros(n, bool)
    terminal[g] = True
    return P, arrival, terminal


@pytest.fixture
def make_grid_env():
    def make(layout: Layout, goal, start, slip: float = 0.0) -> ArrivalEnv:
        P, arrival, terminal = grid_arrays(layout, goal, slip)
        return ArrivalEnv(P, arrival, terminal, layout.index[start])
    return make
