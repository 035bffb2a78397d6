"""Benchmark of the design study's saturation-probability grid (Part A, section 5.2, Fig. 4.6).

``omnispin bench saturation-grid`` evaluates the study's 200 x 200 grid of electronics
positions (40,000 designs: hover, linearization, discrete LQR, Kalman filter and (4.54)) on
the local process pool of :func:`omnispin.toolbox.study_runner.run_tasks`, one task per grid column,
and reports the wall-clock medians and the throughput.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from omnispin.studies.monospinner_design import QUICK, StudyConfig, saturation_task
from omnispin.toolbox.monospinner.design import STATUS_OK, DesignSettings
from omnispin.toolbox.study_runner import Task, run_tasks


def bench_saturation_grid(quick: bool = False, repeats: int | None = None) -> dict[str, Any]:
    """Time the saturation-probability grid of the design study.

    Parameters
    ----------
    quick
        Use the ``--quick`` grid (2,500 designs) instead of the full 40,000.
    repeats
        Number of timed runs (default 3, quick 2); the median is reported.

    Returns
    -------
    dict
        ``designs``, ``workers``, ``times_s``, ``median_s``, ``designs_per_s`` and
        ``ok_designs`` (designs with a saturation probability).
    """
    config = StudyConfig(**QUICK) if quick else StudyConfig()
    repeats = repeats or (2 if quick else 3)
    xs, ys = config.sat_axes()
    settings = DesignSettings()
    tasks = [
        Task(f"sat-x{x:+.5f}", {"x": float(x), "ys": ys.tolist(), "settings": settings}) for x in xs
    ]
    workers = os.cpu_count() or 1
    times = []
    ok = 0
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            results = run_tasks(
                saturation_task, tasks, Path(tmp) / "bench.jsonl", workers=workers,
                progress=False,
            )  # fmt: skip
            times.append(time.perf_counter() - start)
        ok = sum(r["status"] == STATUS_OK for column in results.values() for r in column)
    designs = xs.size * ys.size
    median = statistics.median(times)
    return {
        "benchmark": "saturation-grid",
        "designs": designs,
        "workers": workers,
        "times_s": times,
        "median_s": median,
        "designs_per_s": designs / median,
        "ok_designs": ok,
    }
