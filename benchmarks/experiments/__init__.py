"""Set-ups used only by the benchmarks (not installed): each a config dataclass and its ``run``.

``kitchen_transfer`` (``bench_transfer``), ``microdata_pendulum``, ``microdata_mountaincar`` and
``microdata_hallway`` (``bench_microdata``), ``discovery_continuous`` (``bench_discovery``).
"""
