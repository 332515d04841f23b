"""The README's PushT picture: held-out success of the learned options agent beside its peers.

``python docs/img/make_pusht_plot.py FIGURES`` reads the JSON figure lines that
``python -m benchmarks.bench_pusht`` printed (saved to the file ``FIGURES``) and draws
``pusht_success.png``: the options agent on the T and on the L (IQM over training seeds with its
95 % stratified-bootstrap interval, every seed as a dot), flat SAC at its stated budget, and
LeRobot's Diffusion Policy as recorded (200 human demonstrations).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent


def main(path: str) -> None:
    lines = {}
    for raw in Path(path).read_text(encoding="utf-8").splitlines():
        if raw.startswith("{"):
            line = json.loads(raw)
            lines[line["figure"]] = line
    t, other = lines["pusht_success"], lines["pusht_other_shape_success"]
    rows = [(f"options, learned push model (T)\n{t['learn_steps']:,} env steps", t["iqm"], t["iqm_low"], t["iqm_high"]),
            (f"same code, L-shaped block\n{other.get('eval_episodes', '')} held-out episodes", other["iqm"],
             other["iqm_low"], other["iqm_high"]),
            (t["peer"], t["peer_value"], None, None),
            ("Diffusion Policy (recorded,\n200 demonstrations)", t["recorded_peer_value"], None, None)]
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    for i, (_label, value, low, high) in enumerate(rows):
        ax.barh(i, value, color="tab:blue" if i < 2 else "tab:gray", alpha=0.8)
        if low is not None:
            ax.errorbar(value, i, xerr=[[value - low], [high - value]], color="black", capsize=4)
        ax.text((high if high is not None else value) + 0.02, i, f"{value:.2f}", va="center")
    ax.axvline(0.95, color="tab:green", linestyle="--", linewidth=1)
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.invert_yaxis()
    ax.set_xlim(0, 1.12)
    ax.set_xlabel("success over held-out episodes (coverage > 0.95 within 300 steps)")
    ax.set_title("PushT (gym-pusht), state observation")
    fig.tight_layout()
    fig.savefig(HERE / "pusht_success.png", dpi=120)


if __name__ == "__main__":
    main(sys.argv[1])
