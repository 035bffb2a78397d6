"""Benchmark of the Monospinner analysis chain: hover solution, linearization and PBH tests."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from omnispin.solvers import hover
from omnispin.symbolic import monospinner
from omnispin.toolbox.monospinner.analysis import analyze
from omnispin.toolbox.monospinner.params import MonospinnerParams

__all__ = ["TARGET_S", "bench_analyze"]

#: Target median of one analysis after the Functions are built (issue target).
TARGET_S = 5e-3


def bench_analyze(quick: bool = False) -> dict[str, Any]:
    """Time the one-off Function build and the per-design analysis of the reference vehicle.

    The build time is measured from empty Function caches to the end of the first analysis
    (CasADi graph construction, AD and the first evaluation). The per-design time is the median
    over repeated calls of :func:`omnispin.toolbox.monospinner.analysis.analyze` (hover solution
    from all
    starts, linearization, PBH tests of the three pairs and the U-tests).
    """
    params = MonospinnerParams.reference()
    for builder in (
        monospinner.hover_residual,
        monospinner.linearization,
        hover.multistart_function,
    ):
        builder.cache_clear()
    start = time.perf_counter()
    analyze(params)
    build = time.perf_counter() - start
    repeats = 20 if quick else 200
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        analyze(params)
        times.append(time.perf_counter() - start)
    median = float(np.median(times))
    return {
        "benchmark": "analyze",
        "build_s": build,
        "median_s": median,
        "p90_s": float(np.percentile(times, 90)),
        "repeats": repeats,
        "target_s": TARGET_S,
        "meets_target": median <= TARGET_S,
    }
