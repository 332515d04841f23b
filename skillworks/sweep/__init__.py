"""Sweeps: a declarative grid of variants × seeds over any experiment's dataclass config.

The sweep folder::

    config.json                    the validated spec (a folder is never reused for another spec)
    results.csv                    one row per finished (variant, seed): scalars returned by run()
    failures.csv                   one row per failed attempt (variant, seed, attempt, error)
    failures/<variant>-seed<s>-attempt<k>.txt   the traceback
    runs/<variant>/seed_<s>/       the run folder given to run(), plus result.json
    plots/<curve>.png, summary.md  written at the end, or on demand (``--summarize``)

``run()``'s scalar entries become columns of ``results.csv``; 1-D numeric sequences are
curves, plotted per variant as the mean with a 95% band over seeds.

Backends: ``local`` (default) keeps ``workers`` forked processes, each fed one run at a time,
so a worker that dies is charged to the run it was running and replaced; ``ray`` submits each
run as a one-CPU Ray task, against ``ray.init()`` on this machine or an existing cluster
(``--ray-address``). Workers that do not see the sweep folder (no shared filesystem) run in a
temporary folder and ship its files back. Same seeds give the same numbers on both.

Resuming is exact: a run executes in ``seed_<s>.partial-<id>``, is renamed to ``seed_<s>``
once ``result.json`` is written, and only then gets its row; a re-started sweep drops
partial folders, adopts finished folders that lack a row, and runs what is missing — so a
SIGTERM/SIGKILL of the runner neither loses nor duplicates a row.

Seeds: the top-level ``seeds`` are the sweep's, and each (variant, seed) cell runs one of them
(a config's own ``seeds`` count is set to 1; ``seeds`` in ``[base]`` or a variant is an error
that says so) — :mod:`~skillworks.sweep.spec`.  TensorBoard: every cell whose function takes a
``tensorboard`` keyword is passed the sweep's choice (``Sweep(tensorboard=...)``,
``--no-tensorboard``), so by default each ``runs/<variant>/seed_<s>`` holds TensorBoard events.

What runs: a sweep file's ``example`` is a registered name (:data:`~skillworks.sweep.spec.EXPERIMENTS`,
:func:`~skillworks.sweep.spec.register_experiment`) or an explicit ``"package.module:function"``;
anything else is refused before any import.  One sweep per folder at a time (the folder's lock).

Modules: :mod:`~skillworks.sweep.spec` (the spec and its checks), :mod:`~skillworks.sweep.tasks`
(one run in a worker), :mod:`~skillworks.sweep.backends` (local processes, Ray),
:mod:`~skillworks.sweep.runner` (:class:`Sweep`), :mod:`~skillworks.sweep.summary` (plots,
``summary.md``) and :mod:`~skillworks.sweep.cli` (``python -m skillworks.sweep``).
"""

from .runner import Interrupted, Sweep
from .spec import EXPERIMENTS, SweepConfigError, SweepSpec, build_config, load_spec, register_experiment, resolve_example
from .summary import summarize

__all__ = ["SweepConfigError", "SweepSpec", "Sweep", "Interrupted", "build_config", "load_spec", "resolve_example",
           "summarize", "EXPERIMENTS", "register_experiment"]
