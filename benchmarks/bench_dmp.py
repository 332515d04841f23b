"""DMP benchmark (2-D, 500 steps, 50 basis functions a dimension): fit, rollouts, RMS, beside the DMP libraries.

Task: a 2-D demonstration of 500 samples over 1 s, ``x = t``, ``y = 0.5·sin 2πt``, 50 basis
functions per dimension.  Measured in one run (CPU time, median of ``--repeats``):

* Skillworks ``skills.DMP`` — fit (``imitate``), one rollout, 100 rollouts with different
  weights in one ``rollout_batch`` call, 100 closed-loop PD rollouts of a point mass
  (``rollout_closed_loop``), reproduction RMS.
* movement-primitives — ``DMP(n_dims=2, execution_time=1.0, dt=1/499, n_weights_per_dim=50)``,
  ``imitate(T, Y)``, ``open_loop(step_function="rk4-cython")``; a population is a loop of
  ``set_weights`` + ``open_loop``.
* pydmps — ``DMPs_discrete(n_dmps=2, n_bfs=50, dt=1/500)``, ``imitate_path(y_des=Y.T)``,
  ``rollout()``; weights in ``w``.

RMS = ``sqrt(mean_k ‖y_k − y_demo(t_k)‖²)`` against the analytic demo at each library's own
sample times.  BLAS is pinned to one thread (before NumPy loads) for every library alike:
on a shared 2-core machine OpenBLAS threads make small solves 20× slower.

Usage: ``python -m benchmarks.bench_dmp [--repeats N] [--plot docs/img/dmp_goals.png]``.
Prints a report, then one JSON line per figure: ``dmp_rollout_100`` (ratio = peer/ours),
``dmp_rms`` (ratio = ours/peer), ``dmp_fit`` (ratio = peer/ours), ``dmp_closed_loop_100`` (no peer).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from skills.dmp import DMP, PointMass  # noqa: E402

from benchmarks._report import emit  # noqa: E402

N_SAMPLES, N_BASIS, POP = 500, 50, 100


def demo(t: np.ndarray) -> np.ndarray:
    return np.c_[t, 0.5 * np.sin(2 * np.pi * t)]


def rms(Y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((Y - demo(t)) ** 2, axis=1))))


def cpu_median(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return float(np.median(times))


def perturbed(w: np.ndarray, rng: np.random.Generator, rel: float = 0.05) -> np.ndarray:
    """``POP`` weight vectors around ``w`` (noise ``rel·std(w)``), flat."""
    w = np.ravel(w)
    return w + rel * np.std(w) * rng.standard_normal((POP, w.size))


def bench_ours(repeats: int, rng: np.random.Generator) -> dict[str, float]:
    t = np.linspace(0.0, 1.0, N_SAMPLES)
    Y = demo(t)
    out: dict[str, float] = {}
    out["fit"] = cpu_median(lambda: DMP(2, N_BASIS).imitate(t, Y), repeats)
    out["fit_positions"] = cpu_median(lambda: DMP(2, N_BASIS).imitate(t, Y, method="positions"), repeats)
    out["maps"] = cpu_median(lambda: DMP(2, N_BASIS).imitate(t, Y).rollout(), repeats) - out["fit"]
    dmp = DMP(2, N_BASIS).imitate(t, Y)
    out["rms"] = rms(dmp.rollout(), dmp.times())
    out["rms_positions"] = rms(DMP(2, N_BASIS).imitate(t, Y, method="positions").rollout(), dmp.times())
    assert dmp.times().size == N_SAMPLES
    out["rollout_1"] = cpu_median(dmp.rollout, repeats * 20)
    W = dmp.weights.ravel() + 0.05 * rng.standard_normal((POP, dmp.n_params)) * dmp.param_scale()
    batch = dmp.rollout_batch(W)
    assert batch.shape == (POP, N_SAMPLES, 2)
    out["rollout_100"] = cpu_median(lambda: dmp.rollout_batch(W), repeats * 20)
    plant = PointMass(dt=dmp.dt, mass=1.0)
    res = dmp.rollout_closed_loop(W, plant)
    out["closed_loop_err"] = float(np.abs(res.positions - res.desired).max())
    fitted = dmp.rollout_closed_loop(None, plant)
    out["closed_loop_err_fit"] = float(np.abs(fitted.positions - fitted.desired).max())
    out["closed_loop_100"] = cpu_median(lambda: dmp.rollout_closed_loop(W, plant), repeats * 4)
    return out


def bench_movement_primitives(repeats: int, rng: np.random.Generator) -> dict[str, float] | None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from movement_primitives.dmp import DMP as MPDMP
    except ImportError as e:
        print(f"movement-primitives not available ({e}); pip install movement-primitives pytransform3d")
        return None
    t = np.linspace(0.0, 1.0, N_SAMPLES)
    Y = demo(t)
    dt = 1.0 / (N_SAMPLES - 1)

    def fit() -> MPDMP:
        d = MPDMP(n_dims=2, execution_time=1.0, dt=dt, n_weights_per_dim=N_BASIS)
        d.imitate(t, Y)
        return d

    out = {"fit": cpu_median(fit, repeats)}
    d = fit()
    T, R = d.open_loop(step_function="rk4-cython")
    if T.size != N_SAMPLES:
        raise RuntimeError(f"movement-primitives gave {T.size} samples, expected {N_SAMPLES}")
    out["rms"] = rms(R, T)
    out["rollout_1"] = cpu_median(lambda: d.open_loop(step_function="rk4-cython"), repeats)
    W = perturbed(d.get_weights(), rng)

    def population() -> None:
        for w in W:
            d.set_weights(w)
            d.open_loop(step_function="rk4-cython")

    out["rollout_100"] = cpu_median(population, repeats)
    return out


def bench_pydmps(repeats: int, rng: np.random.Generator) -> dict[str, float] | None:
    try:
        from pydmps import DMPs_discrete
    except ImportError as e:
        print(f"pydmps not available ({e}); pip install pydmps")
        return None
    t = np.linspace(0.0, 1.0, N_SAMPLES)
    Y = demo(t)

    def fit() -> DMPs_discrete:
        d = DMPs_discrete(n_dmps=2, n_bfs=N_BASIS, dt=1.0 / N_SAMPLES)
        d.imitate_path(y_des=Y.T)
        return d

    out = {"fit": cpu_median(fit, repeats)}
    d = fit()
    R = d.rollout()[0]
    out["rms"] = rms(R, (np.arange(R.shape[0]) + 1) * d.dt)   # pydmps: sample k is at (k+1)·dt
    out["max_weight"] = float(np.abs(d.w).max())
    out["rollout_1"] = cpu_median(d.rollout, repeats)
    W = perturbed(d.w, rng).reshape(POP, *d.w.shape)

    def population() -> None:
        for w in W:
            d.w = w
            d.rollout()

    out["rollout_100"] = cpu_median(population, repeats)
    return out


def plot_goals(path: str) -> None:
    """DMPs rolled out to new goals: the spec demo, and a rest-to-rest reach without and with goal scaling."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.linspace(0.0, 1.0, N_SAMPLES)
    m = 10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5                    # minimum-jerk 0 → 1
    reach = np.c_[m, 0.6 * np.sin(np.pi * m) ** 2 + 0.2 * m]
    panels = [("benchmark demo (ends moving: overshoot, then converges)", demo(t), False,
               [[1.0, 0.0], [1.3, 0.4], [0.8, -0.4], [1.5, -0.2], [0.6, 0.3]]),
              ("rest-to-rest reach, default: the shape shifts", reach, False,
               [[1.0, 0.2], [1.4, 0.6], [0.7, -0.3], [1.2, -0.1], [0.4, 0.5]]),
              ("same reach, goal_scaling=True: the shape stretches", reach, True,
               [[1.0, 0.2], [1.4, 0.6], [0.7, -0.3], [1.2, -0.1], [0.4, 0.5]])]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4), dpi=100)
    for ax, (title, Y, scaling, G) in zip(axes, panels):
        G = np.asarray(G)
        dmp = DMP(2, N_BASIS, goal_scaling=scaling).imitate(t, Y)
        R = dmp.rollout_batch(np.repeat(dmp.weights[None], len(G), axis=0), goal=G, t_end=2.0)
        k = N_SAMPLES                                               # samples up to t = τ
        ax.plot(Y[:, 0], Y[:, 1], color="black", lw=5, alpha=0.2, label="demonstration")
        for g, r in zip(G, R):
            line, = ax.plot(r[:k, 0], r[:k, 1], lw=1.5)
            ax.plot(r[k - 1:, 0], r[k - 1:, 1], lw=1.0, ls=":", color=line.get_color())
            ax.plot(*g, marker="*", ms=12, color=line.get_color())
        ax.plot(*dmp.start, "ko", ms=5, label="start")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle("DMP (50 basis functions/dim) adapting to new goals ★  (solid: t ≤ τ, dotted: τ < t ≤ 2τ)",
                 fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats (median)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plot", metavar="PNG", help="also draw the DMP adapting to new goals")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)

    ours = bench_ours(args.repeats, rng)
    mp = bench_movement_primitives(args.repeats, rng)
    pd = bench_pydmps(args.repeats, rng)

    print(f"DMP benchmark task: {N_SAMPLES} samples over 1 s, {N_BASIS} basis functions/dim, 2-D; "
          f"CPU time, median of {args.repeats}")
    print(f"{'':28s}{'fit':>12s}{'1 rollout':>12s}{'100 rollouts':>14s}{'RMS':>11s}")
    print(f"{'skillworks':28s}{ours['fit'] * 1e3:10.2f}ms{ours['rollout_1'] * 1e3:10.3f}ms"
          f"{ours['rollout_100'] * 1e3:12.3f}ms{ours['rms']:11.2e}")
    for name, r in (("movement-primitives (rk4-cy)", mp), ("pydmps", pd)):
        if r is not None:
            print(f"{name:28s}{r['fit'] * 1e3:10.2f}ms{r['rollout_1'] * 1e3:10.3f}ms"
                  f"{r['rollout_100'] * 1e3:12.1f}ms{r['rms']:11.2e}")
    print(f"skillworks, fit on positions: {ours['fit_positions'] * 1e3:.2f} ms, RMS {ours['rms_positions']:.2e}; "
          f"weights->trajectory maps (first rollout, then cached): {ours['maps'] * 1e3:.2f} ms")
    print(f"skillworks, 100 closed-loop PD rollouts of a point mass: {ours['closed_loop_100'] * 1e3:.2f} ms "
          f"(max tracking error {ours['closed_loop_err']:.1e}; {ours['closed_loop_err_fit']:.1e} with the fitted "
          f"weights: the O(dt) lag of a sampled PD law)")
    if pd is not None:
        print(f"pydmps largest fitted weight: {pd['max_weight']:.3g} (its (g - y0) factor, y starts = ends)")
    for name, r in (("movement-primitives", mp), ("pydmps", pd)):
        if r is not None:
            print(f"speed-up over {name}: 100 rollouts {r['rollout_100'] / ours['rollout_100']:.0f}x, "
                  f"fit {r['fit'] / ours['fit']:.1f}x; RMS ratio ours/peer {ours['rms'] / r['rms']:.1e}")

    peer = "movement-primitives" if mp is not None else None
    emit("dmp_rollout_100", ours["rollout_100"], "s", peer, mp and mp["rollout_100"],
         mp and mp["rollout_100"] / ours["rollout_100"])
    emit("dmp_rms", ours["rms"], "demo units", peer, mp and mp["rms"], mp and ours["rms"] / mp["rms"])
    emit("dmp_fit", ours["fit"], "s", peer, mp and mp["fit"], mp and mp["fit"] / ours["fit"])
    emit("dmp_closed_loop_100", ours["closed_loop_100"], "s")
    if args.plot:
        plot_goals(args.plot)


if __name__ == "__main__":
    main()
