"""The one JSON line per benchmark figure (`{figure, value, unit, peer, peer_value, ratio}`), shared by every ``benchmarks/bench_*.py``."""

from __future__ import annotations

import json


def _plain(x):
    """numpy scalars → Python numbers (json cannot encode numpy integers)."""
    return x.item() if hasattr(x, "item") else x


def emit(figure: str, value: float, unit: str, peer: str | None = None, peer_value: float | None = None,
         ratio: float | None = None, **extra) -> dict:
    """Print ``{"figure", "value", "unit", "peer", "peer_value", "ratio"}`` (plus ``extra`` keys,
    e.g. ``budget_steps``) on its own line; return it."""
    line = {"figure": figure, "value": _plain(value), "unit": unit, "peer": peer,
            "peer_value": _plain(peer_value), "ratio": _plain(ratio)}
    line.update({key: _plain(v) for key, v in extra.items()})
    print(json.dumps(line), flush=True)
    return line
