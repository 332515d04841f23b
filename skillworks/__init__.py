"""Skillworks: the application layer (experiments, runs, command line) over options, skills and worlds.

:mod:`skillworks.cli` is the ``skillworks`` command; :mod:`skillworks.commands` what its
commands share (flags from config dataclasses, one-line usage errors, ``--version``);
:mod:`skillworks.experiments` the experiments behind the figures; :mod:`skillworks.sweep`
sweeps of them (variants × seeds, local or Ray); :mod:`skillworks.runs` run folders and
:mod:`skillworks.plots` curves with 95% bands; :mod:`skillworks.bench` and
:mod:`skillworks.render` the ``bench`` and ``render`` commands.
"""
