"""Model-based micro-data control of the lecture particle: episodes until solved, beside lq-CMA-ES and pycma.

Task (as in ``bench_es.py``): 200-step episodes from rest; solved = the first real episode with
a return ≥ −57.615.  Every real episode counts, the exploratory ones too.  Loop, per seed:

1. run one episode of independent uniform forces in the action box ±2 (seeded);
2. fit :class:`skills.dynamics.LinearGaussianModel` (least squares) on all transitions so far;
3. run the controller on the real world; stop if solved, else go to 2 with its transitions added.

Two controllers, two figures:

* ``particle_model_based_episodes`` — receding-horizon control-limited iLQR
  (:class:`skills.lqr.MPC`: horizon 40, replanned every 10 steps, cost
  ``‖p − (2, 2)‖² + 10⁻⁴‖u‖²``, forces within ±2) on the learned model.  This controller is
  **not** the stable-linear policy class for which the task's best return (−54.871) was found.
* ``particle_model_based_policy_episodes`` — the task's own stable-linear policy
  (:func:`skills.policies.particle_structured`), optimised by lq-CMA-ES on the learned model
  (forces clipped to the action box before the model, as the world clips them) until the
  *model* return reaches −57.615 (at most 3000 model rollouts), then run once on the real world.

Peers in the same run, on the real world: lq-CMA-ES (:class:`skills.optimizers.CMAES`,
``surrogate=True``, σ0 = 0.3 × the policy's scale, as ``bench_es.py`` runs it) and pycma
(``cma.CMAEvolutionStrategy``, σ0 = 1) on the stable-linear policy; medians over seeds 1–10,
budget 2000 episodes; ratio = ours / lq-CMA-ES.  Beside the medians: the IQM over the seeds with
its 95 % stratified-bootstrap interval, ours and lq-CMA-ES's, and the probability that a run of ours
needs fewer episodes than one of lq-CMA-ES (``_report.seed_summary``; an unsolved run counts as
``MAX_EPISODES + 1`` = 11, or ``ES_BUDGET + 1`` for the peer, in the IQM and loses to every solved run).

Then, from their own files (each also runs alone):

* ``particle_bo_episodes`` (``_microdata_bo.py``): Bayesian optimisation of the stable-linear
  policy, beside lq-CMA-ES;
* ``pendulum_swingup_model_based_episodes`` and ``gps_policy_success``
  (``_microdata_pendulum.py``): the lecture pendulum swung up by iLQR-MPC on a GP model learned
  episode by episode, beside tabular Q-learning, and the policy distilled by guided policy search
  from 100 held-out starts, beside iLQR-MPC on the true model;
* ``mountaincar_model_based_episodes`` (``_microdata_mountaincar.py``): continuous mountain car,
  a model linear in (v, u, cos 3x) fitted from the episodes so far and iLQR-MPC, episodes until a
  return > 90, beside the lecture ES;
* ``model_based_hallway_skill_episodes`` (``_microdata_hallway.py``): a continuous four-room hallway
  skill from a linear model and MPC along the planner path, episodes of interaction until 0.9
  held-out success, beside the DMP and CEM skills counted the same way;
* ``cartpole_swingup_trials``, ``cartpole_swingup_data_seconds``, ``cartpole_swingup_replicates_solved``
  and ``cartpole_swingup_wall_seconds`` (``_microdata_cartpole.py``): PILCO's cart-pole swing-up by a
  GP and iLQR, trials until 90 % of 100 held-out starts are solved, beside the recorded figures of
  GP-MPC, PILCO and Black-DROPS; 3 replicates by default, 10 with ``--full``.

``python -m benchmarks.bench_microdata [--full]``
"""

from __future__ import annotations

import sys
import time

import numpy as np


from benchmarks import _microdata_bo
from benchmarks import _microdata_cartpole
from benchmarks import _microdata_hallway
from benchmarks import _microdata_mountaincar
from benchmarks import _microdata_pendulum
from benchmarks._report import emit, seed_summary
from benchmarks.bench_es import episodes as es_episodes
from benchmarks.bench_es import pycma_direct, task
from skills import optimizers as O
from skills.dynamics import LinearGaussianModel, TransitionBuffer
from skills.lqr import MPC, MPCConfig, QuadraticCost
from skills.policies import particle_structured
from worlds.particle import MAX_FORCE, SOLVED_RETURN, TARGET, ParticleEnv

SEEDS = tuple(range(1, 11))
MAX_EPISODES = 10
ES_BUDGET = 2000
MODEL_BUDGET = 3000


def real_episode(act, buf: TransitionBuffer) -> float:
    """One 200-step episode of ``act(obs)`` on the particle; its transitions go into ``buf``."""
    env = ParticleEnv()
    s, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        a = np.asarray(act(s), dtype=float)
        s2, r, term, trunc, _ = env.step(a)
        buf.add(s, a, s2)
        total, s, done = total + r, s2, term or trunc
    return total


def mpc_controller(model: LinearGaussianModel):
    cost = QuadraticCost(np.diag([1.0, 1.0, 0.0, 0.0]), 1e-4 * np.eye(2), x_ref=np.array([*TARGET, 0.0, 0.0]))
    mpc = MPC(lambda X, U: model.predict(X, U)[0], cost, -MAX_FORCE, MAX_FORCE,
              MPCConfig(horizon=40, replan_every=10, iterations=30))
    mpc.reset()
    return mpc.act


def policy_on_model(model: LinearGaussianModel, seed: int):
    """The stable-linear policy, optimised by lq-CMA-ES on rollouts of the learned model."""
    policy = particle_structured()

    def model_returns(X):
        X = np.atleast_2d(X)
        s, total = np.zeros((len(X), 4)), np.zeros(len(X))
        with np.errstate(all="ignore"):
            for _ in range(200):
                u = np.clip(policy.batch_act(X, s), -MAX_FORCE, MAX_FORCE)
                u = np.where(np.isfinite(u), u, 0.0)
                s = s @ model.A.T + u @ model.B.T + model.c
                total -= np.linalg.norm(s[:, :2] - np.asarray(TARGET), axis=1)
        return np.where(np.isfinite(total), total, np.nan)

    opt = O.CMAES(np.zeros(6), 0.3, scale=policy.param_scale(), seed=seed, surrogate=True)
    result = O.maximize(None, opt, max_evals=MODEL_BUDGET, batch=model_returns, target=SOLVED_RETURN, progress=False)
    policy.set_params(result.x)
    return policy.act


def model_based(controller, seed: int) -> tuple[float, list[float]]:
    """Real episodes until solved (∞ past ``MAX_EPISODES``) and the return of each."""
    rng = np.random.default_rng(seed)
    buf = TransitionBuffer(4, 2)
    returns = [real_episode(lambda s: rng.uniform(-MAX_FORCE, MAX_FORCE, 2), buf)]
    while returns[-1] < SOLVED_RETURN and len(returns) < MAX_EPISODES:
        model = LinearGaussianModel().fit(*buf.arrays())
        returns.append(real_episode(controller(model, seed), buf))
    return (float(len(returns)) if returns[-1] >= SOLVED_RETURN else float("inf")), returns


def finite(v: float) -> float | None:
    return v if np.isfinite(v) else None


def main() -> None:
    policy = particle_structured()
    scale, returns = policy.param_scale(), task(policy)
    print(f"Particle, real episodes to a return ≥ {SOLVED_RETURN} (median of seeds {SEEDS[0]}–{SEEDS[-1]})")
    rows, per_seed = {}, {}
    for name, run in (
            ("model-based, iLQR-MPC", lambda s: model_based(lambda m, _s: mpc_controller(m), s)),
            ("model-based, stable-linear by lq-CMA-ES on the model", lambda s: model_based(policy_on_model, s)),
            ("lq-CMA-ES (σ0 = 0.3)", lambda s: (es_episodes(
                lambda k: O.CMAES(np.zeros(6), 0.3, scale=scale, seed=k, surrogate=True), returns, s, ES_BUDGET), [])),
            ("pycma (σ0 = 1)", lambda s: (pycma_direct(np.zeros(6), returns, s, ES_BUDGET), []))):
        t = time.perf_counter()
        out = [run(s) for s in SEEDS]
        eps = per_seed[name] = [o[0] for o in out]
        rows[name] = float(np.median(eps))
        last = [f"{o[1][-1]:.3f}" for o in out if o[1]]
        print(f"{name:54s} median {rows[name]:6.0f}  per seed {[f'{e:.0f}' for e in eps]}"
              f"{'  final returns ' + str(last) if last else ''}  {time.perf_counter() - t:.1f} s", flush=True)
    peer, pycma = rows["lq-CMA-ES (σ0 = 0.3)"], rows["pycma (σ0 = 1)"]
    for figure, name in (("particle_model_based_episodes", "model-based, iLQR-MPC"),
                         ("particle_model_based_policy_episodes",
                          "model-based, stable-linear by lq-CMA-ES on the model")):
        ours = rows[name]
        emit(figure, finite(ours), "episodes", "lq-CMA-ES (skills.optimizers.CMAES, surrogate)", finite(peer),
             ours / peer if np.isfinite(ours) and np.isfinite(peer) else None,
             pycma_episodes=finite(pycma), seeds=len(SEEDS),
             **seed_summary(per_seed[name], per_seed["lq-CMA-ES (σ0 = 0.3)"], higher_is_better=False,
                            cap=MAX_EPISODES + 1, peer_cap=ES_BUDGET + 1))
    _microdata_bo.figures()
    _microdata_pendulum.figures()
    _microdata_mountaincar.figures()
    _microdata_hallway.figures()
    _microdata_cartpole.figures(full="--full" in sys.argv[1:])


if __name__ == "__main__":
    main()
