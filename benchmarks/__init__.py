"""Side-by-side benchmarks of Skillworks against its peers: ``python -m benchmarks.bench_<name>`` from the
checkout's root (or ``skillworks bench <name>``).  Not installed: they ship with the source."""
