"""Success of the SEDS hallway skill against the DMP hallway skill, in and far outside the demonstrations' region.

Task (:mod:`skillworks.tasks.hallway.seds`): for each of the eight hallway options of
the continuous four rooms and each of 5 seeds, 4 planner demonstrations from the half of the
room nearest the hallway; a :class:`skills.seds.SEDS` (Khansari-Zadeh & Billard 2011;
3 components, contraction margin δ = 0.5/s, speed gain 2, saturated at the world's speed) and
the DMP that :func:`skillworks.tasks.hallway.skills.imitated_dmp` builds (imitation only) are fitted to the same
demonstrations and run as ``Option.from_skill`` options in ``FourRoomsEnv`` from the same starts:
20 held-out starts inside the demonstrations' bounding box, 20 starts in the room outside it
(grown by half a cell), and starts at the room's other hallway moving in.

Figures (value: SEDS's success fraction; peer ``"DMP (skillworks)"``: the DMP's from the same
starts; ratio = ours / peer): ``seds_far_start_success``, ``seds_heldout_success``,
``seds_door_start_success``, and ``seds_far_start_success_small_margin`` — the same with
δ = 0.05/s, a field that imitates the demonstrations more closely (mean relative squared
velocity error in ``seds_fit_error``) and is trapped more often by the walls.
δ = 0.5 was chosen after comparing δ ∈ {0.05, 0.2, 0.5} on these same seeds, so the main
figures are optimistic for SEDS.  Each success figure also carries the IQM of the per-seed success
fractions with its 95 % stratified-bootstrap interval, the DMP's, and the probability that a seed's
SEDS fraction exceeds a seed's DMP fraction (``_report.seed_summary``).
``python -m benchmarks._course_seds`` (about 1 min on 2 cores).
"""

from __future__ import annotations



from benchmarks._report import emit, seed_summary
from skillworks.tasks.hallway.seds import SedsHallwayConfig, run

PEER = "DMP (skillworks)"
SMALL_MARGIN = 0.05


def _ratio(ours: float, peer: float) -> float | None:
    return ours / peer if peer > 0 else None


def figures() -> None:
    """Run the comparison at the default margin and at ``SMALL_MARGIN``; emit one line per figure."""
    config = SedsHallwayConfig()
    main = run(config)
    small = run(SedsHallwayConfig(margin=SMALL_MARGIN))
    common = {"seeds": config.seeds, "margin": config.margin}
    for figure, where in (("seds_far_start_success", "far"), ("seds_heldout_success", "heldout"),
                          ("seds_door_start_success", "door")):
        ours, peer = main[f"seds_{where}_success"], main[f"dmp_{where}_success"]
        emit(figure, ours, "fraction", PEER, peer, _ratio(ours, peer), starts=main[f"{where}_starts"],
             per_seed=main[f"seds_{where}_per_seed"], peer_per_seed=main[f"dmp_{where}_per_seed"], **common,
             **seed_summary(main[f"seds_{where}_per_seed"], main[f"dmp_{where}_per_seed"]))
    ours, peer = small["seds_far_success"], small["dmp_far_success"]
    emit("seds_far_start_success_small_margin", ours, "fraction", PEER, peer, _ratio(ours, peer),
         starts=small["far_starts"], per_seed=small["seds_far_per_seed"], seeds=config.seeds, margin=SMALL_MARGIN,
         **seed_summary(small["seds_far_per_seed"], small["dmp_far_per_seed"]))
    emit("seds_fit_error", main["seds_fit_error_mean"], "relative squared velocity error",
         small_margin_value=small["seds_fit_error_mean"], **common)


if __name__ == "__main__":
    figures()
