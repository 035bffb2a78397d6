"""Benchmarks run by ``omnispin bench NAME``.

:data:`BENCHMARKS` maps a name to ``"module:function"``; the function takes ``quick: bool``
and returns a JSON-serialisable dict of measured medians (seconds) and the targets they are
compared with.
"""

__all__ = ["BENCHMARKS"]

BENCHMARKS: dict[str, str] = {
    "analyze": "omnispin.toolbox.bench.analyze:bench_analyze",
    "compensation": "omnispin.toolbox.bench.compensation:bench_compensation",
    "informative": "omnispin.toolbox.bench.informative:bench_informative",
    "omav-allocation": "omnispin.toolbox.bench.omav:bench_allocation",
    "omav-sim": "omnispin.toolbox.bench.omav:bench_simulation",
    "mpc": "omnispin.toolbox.bench.mpc:bench_mpc",
    "monte-carlo": "omnispin.toolbox.bench.simulation:bench_monte_carlo",
    "observer": "omnispin.toolbox.bench.observer:bench_observer",
    "saturation-grid": "omnispin.toolbox.bench.design:bench_saturation_grid",
    "sliding": "omnispin.toolbox.bench.sliding:bench_sliding",
}
