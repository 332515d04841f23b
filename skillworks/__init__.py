"""Skillworks: the application layer (experiments, runs, command line) over options, skills and worlds.

:mod:`skillworks.cli` is the ``skillworks`` command; :mod:`skillworks.commands` what its
commands share (flags from config dataclasses, one-line usage errors, ``--version``);
:mod:`skillworks.experiments` the experiments behind the figures; :mod:`skillworks.sweep`
sweeps of them (variants × seeds, local or Ray); :mod:`skillworks.runs` run folders and
:mod:`skillworks.plots` curves with 95% bands; :mod:`skillworks.bench` and
:mod:`skillworks.render` the ``bench`` and ``render`` commands.
"""

from importlib import metadata as _metadata

try:
    __version__: str = _metadata.version("skillworks")
    """The installed distribution's version (its metadata, written from ``pyproject.toml`` at install)."""
except _metadata.PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
