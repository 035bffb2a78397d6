"""Benchmark of the design study's saturation-probability grid (Part A, section 5.2, Fig. 4.6).

``omnispin bench saturation-grid`` evaluates the study's 200 x 200 grid of electronics
positions (40,000 designs: hover, linearization, discrete LQR, Kalman filter and (4.54)) with
the batched path (:func:`omnispin.toolbox.monospinner.design.evaluate_saturation_batch`) on
the local process pool of :func:`omnispin.toolbox.study_runner.run_tasks`, one task per grid
column, as the study does: the absolute time.

In the same run, one process compares the two paths on every twentieth column (tenth with
``--quick``): the batched path on the whole columns, and the reference path
(:func:`omnispin.toolbox.monospinner.design.evaluate_design`, one design at a time:
multi-start hover search, linearization, python-control's ``lqr``, ``dlqr``, ``dlqe`` and
``dlyap``, which call SciPy's ``solve_continuous_are``, ``solve_discrete_are`` and
``solve_discrete_lyapunov``) on every twentieth (tenth) design of those columns. Both are
timed after a warm-up, so that building CasADi Functions is not counted; the ratio of the
time per design is reported with the agreement of the two paths.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.toolbox.monospinner.design import (
    QUICK_SATURATION_GRID,
    SATURATION_GRID,
    STATUS_OK,
    DesignSettings,
    evaluate_design,
    evaluate_saturation_batch,
    saturation_task,
    saturation_tasks,
)
from omnispin.toolbox.study_runner import run_tasks

__all__ = ["BASELINE_STRIDE", "QUICK_BASELINE_STRIDE", "bench_saturation_grid"]

#: Columns of the grid between two compared columns, rows between two baseline designs.
BASELINE_STRIDE = 20
QUICK_BASELINE_STRIDE = 10


def _log10_difference(batch: dict[str, Any], reference: dict[str, Any]) -> float:
    if batch["status"] != STATUS_OK or reference["status"] != STATUS_OK:
        return 0.0
    return abs(batch["log10_saturation_probability"] - reference["log10_saturation_probability"])


def bench_saturation_grid(quick: bool = False, repeats: int | None = None) -> dict[str, Any]:
    """Time the saturation-probability grid of the design study against one-at-a-time SciPy.

    Parameters
    ----------
    quick
        Use the ``--quick`` grid (2,500 designs) instead of the full 40,000.
    repeats
        Number of timed runs (default 3, quick 2); medians are reported.

    Returns
    -------
    dict
        The grid on the pool: ``designs``, ``workers``, ``times_s``, ``median_s``,
        ``designs_per_s``, ``ok_designs``. The comparison in one process: ``batch_designs``,
        ``batch_s_per_design``, ``baseline_designs``, ``baseline_s_per_design``, ``ratio``
        (baseline over batched time per design), ``baseline_status_agrees`` and
        ``baseline_max_log10_difference`` (the two paths on the baseline's designs).
    """
    grid = QUICK_SATURATION_GRID if quick else SATURATION_GRID
    stride = QUICK_BASELINE_STRIDE if quick else BASELINE_STRIDE
    repeats = repeats or (2 if quick else 3)
    settings = DesignSettings()
    tasks = saturation_tasks(grid, settings)
    workers = os.cpu_count() or 1
    times = []
    results: dict[str, Any] = {}
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            results = run_tasks(
                saturation_task, tasks, Path(tmp) / "bench.jsonl", workers=workers,
                progress=False,
            )  # fmt: skip
            times.append(time.perf_counter() - start)
    ok = sum(r["status"] == STATUS_OK for column in results.values() for r in column)

    xs, ys = grid.axes()
    columns = xs[::stride]
    sub_ys = ys[::stride]
    evaluate_saturation_batch(np.column_stack([columns[:1], sub_ys[:1]]), settings)  # warm-up
    evaluate_design(float(columns[0]), float(sub_ys[0]), settings)
    batch_times, baseline_times = [], []
    batch: dict[tuple[float, float], dict[str, Any]] = {}
    reference: list[dict[str, Any]] = []
    for _ in range(repeats):
        start = time.perf_counter()
        for x in columns:
            points = np.column_stack([np.full(ys.size, x), ys])
            batch.update({(r["x"], r["y"]): r for r in evaluate_saturation_batch(points, settings)})
        batch_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        reference = [evaluate_design(float(x), float(y), settings) for x in columns for y in sub_ys]
        baseline_times.append(time.perf_counter() - start)
    pairs = [(batch[(r["x"], r["y"])], r) for r in reference]
    batch_per_design = statistics.median(batch_times) / (columns.size * ys.size)
    baseline_per_design = statistics.median(baseline_times) / len(reference)
    median = statistics.median(times)
    return {
        "benchmark": "saturation-grid",
        "designs": grid.size,
        "workers": workers,
        "times_s": times,
        "median_s": median,
        "designs_per_s": grid.size / median,
        "ok_designs": ok,
        "batch_designs": int(columns.size * ys.size),
        "batch_s_per_design": batch_per_design,
        "baseline_designs": len(reference),
        "baseline_s_per_design": baseline_per_design,
        "ratio": baseline_per_design / batch_per_design,
        "baseline_status_agrees": all(b["status"] == r["status"] for b, r in pairs),
        "baseline_max_log10_difference": max(_log10_difference(b, r) for b, r in pairs),
    }
