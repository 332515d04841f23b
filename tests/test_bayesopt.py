"""Bayesian optimisation: Branin's known minimum, the trust-region rule by hand, bounds, seeds, bad input."""

import math
import subprocess
import sys

import numpy as np
import pytest

from skills import optimizers as O
from skills.bayesopt import BayesOpt, BayesOptConfig, check_bounds, warp_values

BRANIN_MIN = 0.397887
BRANIN_BOUNDS = (np.array([-5.0, 0.0]), np.array([10.0, 15.0]))


def branin(x):
    """Branin–Hoo: ``(x2 − 5.1x1²/(4π²) + 5x1/π − 6)² + 10(1 − 1/(8π))cos x1 + 10``, minimum 0.397887."""
    x1, x2 = x
    return float((x2 - 5.1 * x1 ** 2 / (4 * math.pi ** 2) + 5 * x1 / math.pi - 6) ** 2
                 + 10 * (1 - 1 / (8 * math.pi)) * math.cos(x1) + 10)


def test_branin_function_has_its_known_minimum():
    for x in ((-math.pi, 12.275), (math.pi, 2.275), (9.42478, 2.475)):
        assert branin(x) == pytest.approx(BRANIN_MIN, abs=1e-6)


@pytest.mark.slow
def test_branin_minimum_within_0_05_in_30_evaluations_on_9_of_10_seeds():
    hits = 0
    for seed in range(10):
        r = O.minimize(branin, BayesOpt(BRANIN_BOUNDS, seed=seed), max_evals=30, target=BRANIN_MIN + 0.05,
                       progress=False)
        assert r.n_evals <= 30 and r.value >= BRANIN_MIN - 1e-9
        hits += r.solved_at is not None
    assert hits >= 9


def test_unit_cube_round_trip_and_design_inside_the_bounds():
    opt = BayesOpt(BRANIN_BOUNDS, seed=3)
    X = opt.ask()
    assert X.shape == (4, 2)                       # default n_init = 4
    assert np.all(X >= BRANIN_BOUNDS[0]) and np.all(X <= BRANIN_BOUNDS[1])
    assert np.allclose(opt.from_unit(opt.to_unit(X)), X, rtol=0, atol=1e-12)
    assert np.allclose(opt.to_unit(BRANIN_BOUNDS[1]), 1.0) and np.allclose(opt.to_unit(BRANIN_BOUNDS[0]), 0.0)


def test_include_x0_puts_x0_first_in_the_design():
    opt = BayesOpt(BRANIN_BOUNDS, x0=[1.0, 2.0], config=BayesOptConfig(n_init=5, include_x0=True), seed=0)
    X = opt.ask()
    assert X.shape == (5, 2) and np.allclose(X[0], [1.0, 2.0])


def test_trust_region_doubles_after_successes_and_halves_after_failures():
    cfg = BayesOptConfig(n_init=2, success_tol=2, failure_tol=3, length_init=0.4, length_max=1.6)
    opt = BayesOpt((np.zeros(2), np.ones(2)), config=cfg)
    opt.tell(np.array([[0.5, 0.5], [0.9, 0.9]]), [10.0, 20.0])
    assert opt.length == 0.4
    for value, length in ((9.0, 0.4), (8.0, 0.8), (8.0, 0.8), (8.0, 0.8), (8.0, 0.4)):
        opt.tell(np.array([[0.1, 0.2]]), [value])
        assert opt.length == length
    opt.lengthscales = np.array([1.0, 4.0])        # w = ℓ / √(ℓ1ℓ2) = (0.5, 2)
    low, high = opt.region()
    best = np.array([0.1, 0.2])                    # the first point valued 8
    assert np.allclose(low, np.clip(best - np.array([0.5, 2.0]) * 0.2, 0, 1))
    assert np.allclose(high, np.clip(best + np.array([0.5, 2.0]) * 0.2, 0, 1))


def test_trust_region_reopens_below_its_minimum_length():
    cfg = BayesOptConfig(n_init=2, failure_tol=1, length_init=0.5, length_min=0.2)
    opt = BayesOpt((np.zeros(1), np.ones(1)), config=cfg)
    opt.tell(np.array([[0.5], [0.6]]), [1.0, 2.0])
    lengths = []
    for _ in range(3):
        opt.tell(np.array([[0.7]]), [3.0])
        lengths.append(opt.length)
    assert lengths == [0.25, 0.5, 0.25]             # 0.125 < 0.2 re-opens to 0.5


def test_warp_values_standardise_and_keep_the_order():
    f = np.array([3.0, 100.0, 1.0, 7.0])
    for warp in ("none", "log"):
        y = warp_values(f, warp)
        assert y.mean() == pytest.approx(0.0, abs=1e-12) and y.std() == pytest.approx(1.0)
        assert np.array_equal(np.argsort(y), np.argsort(f))
    z = np.log(f - 1.0 + 99.0)
    assert np.allclose(warp_values(f, "log"), (z - z.mean()) / z.std())
    assert np.array_equal(warp_values(np.full(3, 2.0), "none"), np.zeros(3))


def test_a_step_proposes_a_point_inside_the_trust_region():
    opt = BayesOpt(BRANIN_BOUNDS, seed=1)
    opt.tell(X := opt.ask(), [branin(x) for x in X])
    x = opt.ask()
    low, high = opt.region()
    u = opt.to_unit(x)
    assert x.shape == (1, 2) and np.all(u >= low - 1e-9) and np.all(u <= high + 1e-9)


SCRIPT = """
import numpy as np
from skills import optimizers as O
from skills.bayesopt import BayesOpt
r = O.minimize(lambda x: float(np.sum((x - 0.3) ** 2)), BayesOpt((np.zeros(2), np.ones(2)), seed=4),
               max_evals=7, progress=False)
print(repr(np.asarray(r.history.points).tolist()))
"""


def test_same_seed_same_asks_in_a_new_process():
    out = [subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True,
                          env={"PYTHONHASHSEED": str(h), "PATH": "", "OMP_NUM_THREADS": "1"}, cwd=".").stdout
           for h in (1, 2)]
    assert out[0] == out[1] and out[0].count("[") == 8


@pytest.mark.parametrize("bounds", [
    (np.zeros(2), np.zeros(2)), (np.ones(2), np.zeros(2)), (np.zeros(2), np.ones(3)),
    (np.zeros(2), np.array([1.0, np.inf])), (np.zeros(0), np.zeros(0)), (np.zeros(2),), "ab"])
def test_bad_bounds(bounds):
    with pytest.raises(ValueError, match="bounds"):
        check_bounds(bounds)
    with pytest.raises(ValueError, match="bounds"):
        BayesOpt(bounds)


def test_bad_input():
    box = (np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match="x0 must lie within bounds"):
        BayesOpt(box, x0=[0.5, 1.5])
    with pytest.raises(ValueError, match="x0 has 3 entries"):
        BayesOpt(box, x0=np.zeros(3))
    opt = BayesOpt(box)
    with pytest.raises(ValueError, match="X must lie within bounds"):
        opt.tell(np.array([[0.5, 2.0]]), [1.0])
    with pytest.raises(ValueError, match="X must have 2 columns"):
        opt.tell(np.zeros((1, 3)), [1.0])
    for n_init in (0, 1, 2.5, True):
        with pytest.raises(ValueError, match="n_init"):
            BayesOptConfig(n_init=n_init)
    for field, bad in (("nu", 2.0), ("warp", "rank"), ("noise", 0.0), ("length_init", 5.0), ("failure_tol", 0)):
        with pytest.raises(ValueError, match=field):
            BayesOptConfig(**{field: bad})
