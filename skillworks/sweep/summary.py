"""Sweep summaries: ``plots/<curve>.png`` and ``summary.md`` from what a sweep folder holds.

``run()``'s scalar entries are the columns of ``results.csv`` (a table per column: mean
with a 95% interval over seeds, per variant); its 1-D numeric sequences are curves, plotted
per variant as the mean with a 95% band over seeds.  Partial sweeps summarise too.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..plots import plot_curves, summary_table
from ..runs import CsvLog, RunFolder
from .spec import SweepConfigError, SweepSpec

__all__ = ["summarize"]

def summarize(out: str | os.PathLike) -> str:
    """Write ``plots/<curve>.png`` and ``summary.md`` from what a (possibly partial) sweep holds."""
    out = Path(out)
    spec_path = out / RunFolder.CONFIG
    if not spec_path.exists():
        raise SweepConfigError(f"{out} is not a sweep folder (no {RunFolder.CONFIG})")
    spec = SweepSpec.from_dict(json.loads(spec_path.read_text(encoding="utf-8")), source=str(spec_path))
    rows = CsvLog(out / "results.csv").rows()
    for r in rows:
        r["variant"] = str(r["variant"])
    total = len(spec.variants) * len(spec.seeds)
    failures = CsvLog(out / "failures.csv").rows()
    lines = [f"# Sweep `{spec.name or out.name}` — example `{spec.example}`", "",
             f"{len(rows)} of {total} runs finished ({len(spec.variants)} variants × {len(spec.seeds)} seeds)"
             + (f"; {len(failures)} failed attempt(s), see failures.csv" if failures else "") + ".", ""]
    if rows:
        columns = [k for k in rows[0] if k not in ("variant", "seed", "attempts", "seconds")
                   and all(isinstance(r[k], (int, float)) and not isinstance(r[k], bool) for r in rows)]
        columns.append("seconds")  # the run time, last
        for column in columns:
            finals = {v: np.array([r[column] for r in rows if r["variant"] == v], dtype=float)
                      for v in spec.variants if any(r["variant"] == v for r in rows)}
            lines += [f"## {column}", "", summary_table(finals, metric=column)]
    curves: dict[str, dict[str, list]] = {}
    for vname in spec.variants:
        for seed in spec.seeds:
            path = out / "runs" / vname / f"seed_{seed}" / "result.json"
            if path.exists():
                for cname, values in json.loads(path.read_text(encoding="utf-8"))["curves"].items():
                    curves.setdefault(cname, {}).setdefault(vname, []).append(values)
    if curves:
        lines += ["## Curves", ""]
    for cname, by_variant in curves.items():
        arrays = {}
        for vname, runs in by_variant.items():
            length = min(len(r) for r in runs)
            if length:
                arrays[vname] = np.array([r[:length] for r in runs], dtype=float)
        if not arrays:
            continue
        positive = all(np.all(a > 0) for a in arrays.values())
        logy = positive and max(a.max() for a in arrays.values()) / min(a.min() for a in arrays.values()) > 100
        path = plot_curves(arrays, out / "plots" / f"{cname}.png", ylabel=cname,
                           title=f"{spec.name or out.name}: {cname} (mean, 95% CI)", logy=logy)
        lines += [f"![{cname}]({path.relative_to(out).as_posix()})", ""]
    text = "\n".join(lines)
    tmp = out / "summary.md.tmp"
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, out / "summary.md")
    return text
