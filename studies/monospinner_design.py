"""Design study of the Monospinner over the electronics position (Part A, section 5.2).

``omnispin study monospinner-design`` evaluates the simplified mechanical model (section 5.1) of
:mod:`omnispin.toolbox.monospinner.mass_model` on two grids of electronics positions in the design
frame D and writes:

* ``saturation_probability.png``/``.pdf``: the probability of input saturation per control
  step (4.54) on the fine grid, log colour scale, hatched where no hover solution exists
  (Fig. 4.6 analog); table ``saturation.csv`` / ``saturation.parquet``.
* ``monte_carlo_failures.png``/``.pdf``: the number of failures among the perturbed vehicles
  of each design on the coarse grid (Fig. 4.7 analog), from
  :func:`omnispin.toolbox.monospinner.robustness.monte_carlo`; table ``monte_carlo.csv`` /
  ``monte_carlo.parquet``.
* ``summary.json``: the JSON summary (keys documented in ``docs/monospinner-design.md``),
  with the settings and package versions that produced it.

Both maps mark the thesis's chosen position ``(-0.32, -0.03) m`` and the study's best design
(fewest Monte Carlo failures, ties broken by the smaller saturation probability).

Execution goes through :func:`omnispin.toolbox.study_runner.run_tasks`: one task per grid column of
the saturation map and one per design of the Monte Carlo map, on a local process pool or a
Dask cluster (``scheduler``), resumable (``resume``), with per-task seeds from ``seed``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.csv as pa_csv  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from omnispin.toolbox.monospinner.analysis import analyze  # noqa: E402
from omnispin.toolbox.monospinner.control import (  # noqa: E402
    UncontrollableDesignError,
    design_controller,
)
from omnispin.toolbox.monospinner.design import (  # noqa: E402
    QUICK_SATURATION_GRID,
    RECORD_KEYS,
    SATURATION_GRID,
    STATUS_NO_HOVER,
    STATUS_OK,
    STATUS_UNCONTROLLABLE,
    DesignGrid,
    DesignSettings,
    evaluate_saturation_batch,
    saturation_task,
    saturation_tasks,
)
from omnispin.toolbox.monospinner.mass_model import THESIS_CHOSEN_POSITION, design_vehicle  # noqa: E402
from omnispin.toolbox.monospinner.robustness import monte_carlo  # noqa: E402
from omnispin.toolbox.params import ParameterError, scalar  # noqa: E402
from omnispin.toolbox.study_runner import Task, check_resume, run_tasks  # noqa: E402

__all__ = ["KNOWN_OPTIONS", "QUICK", "TITLE", "StudyConfig", "monte_carlo_task", "run"]

TITLE = "Monospinner design: saturation probability and Monte Carlo robustness (Figs. 4.6, 4.7)"


@dataclass(frozen=True)
class StudyConfig:
    """Grids and Monte Carlo settings of one run (stored in ``run.json`` for resuming).

    The saturation grid has ``n_sat x n_sat`` points spaced ``sat_step`` from ``origin``; the
    Monte Carlo grid ``n_mc x n_mc`` points spaced ``mc_step`` (thesis: 0.001 m and 0.02 m).
    """

    origin: tuple[float, float] = SATURATION_GRID.origin
    sat_step: float = SATURATION_GRID.step
    n_sat: int = SATURATION_GRID.n
    mc_step: float = 0.02
    n_mc: int = 11
    vehicles: int = 200
    perturbation: float = 0.05
    duration_s: float = 10.0
    failure_distance_m: float = 5.0
    seed: int = 0

    @property
    def sat_grid(self) -> DesignGrid:
        """The saturation grid."""
        return DesignGrid(self.origin, self.sat_step, self.n_sat)

    def sat_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Coordinates of the saturation grid in D [m]."""
        return self.sat_grid.axes()

    def mc_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Coordinates of the Monte Carlo grid in D [m]."""
        i = np.arange(self.n_mc)
        return self.origin[0] + self.mc_step * i, self.origin[1] + self.mc_step * i


#: ``--quick``: 50 x 50 saturation designs, 8 x 8 Monte Carlo designs of 50 vehicles.
QUICK = {
    "sat_step": QUICK_SATURATION_GRID.step,
    "n_sat": QUICK_SATURATION_GRID.n,
    "mc_step": 0.0285,
    "n_mc": 8,
    "vehicles": 50,
}

KNOWN_OPTIONS = ("scheduler", "resume", "seed", "workers", "perturbation", "vehicles")


def monte_carlo_task(payload: dict[str, Any], seed: np.random.SeedSequence) -> dict[str, Any]:
    """Monte Carlo robustness test of one design (section 5.2)."""
    x, y = payload["x"], payload["y"]
    settings: DesignSettings = payload["settings"]
    record: dict[str, Any] = {"x": x, "y": y, "failures": None, "median_final_distance": None}
    vehicle = design_vehicle((x, y), settings.mass_model)
    analysis = analyze(vehicle)
    if analysis.linearization is None:
        return {**record, "status": STATUS_NO_HOVER, "reason": analysis.hover.reason}
    try:
        design = design_controller(vehicle, settings.costs, settings.noise, analysis)
    except UncontrollableDesignError as exc:
        return {**record, "status": STATUS_UNCONTROLLABLE, "reason": str(exc)}
    result = monte_carlo(
        design,
        vehicle,
        n_vehicles=payload["vehicles"],
        perturbation=payload["perturbation"],
        duration=payload["duration_s"],
        seed=seed,
        failure_distance=payload["failure_distance_m"],
    )
    return {
        **record,
        "status": STATUS_OK,
        "reason": "ok",
        "failures": result.failures,
        "median_final_distance": float(np.median(result.final_distance)),
    }


def _config(quick: bool, options: dict[str, Any]) -> StudyConfig:
    unknown = set(options) - set(KNOWN_OPTIONS)
    if unknown:
        raise ParameterError(f"options.{sorted(unknown)[0]}", f"unknown (known: {KNOWN_OPTIONS})")
    changes: dict[str, Any] = dict(QUICK) if quick else {}
    if options.get("seed") is not None:
        changes["seed"] = int(options["seed"])
    if options.get("perturbation") is not None:
        changes["perturbation"] = scalar(options["perturbation"], "perturbation", positive=True)
        if changes["perturbation"] >= 1.0:
            raise ParameterError("perturbation", "must be < 1 (a fraction of the nominal value)")
    if options.get("vehicles") is not None:
        vehicles = options["vehicles"]
        if isinstance(vehicles, bool) or int(vehicles) != vehicles or vehicles < 1:
            raise ParameterError("vehicles", "must be a positive integer")
        changes["vehicles"] = int(vehicles)
    return StudyConfig(**changes)


def _write_table(rows: list[dict[str, Any]], columns: tuple[str, ...], stem: Path) -> None:
    table = pa.table({c: [r.get(c) for r in rows] for c in columns})
    pq.write_table(table, stem.with_suffix(".parquet"))
    pa_csv.write_csv(table, stem.with_suffix(".csv"))


def _grid(rows: list[dict], xs: np.ndarray, ys: np.ndarray, key: str) -> np.ndarray:
    """Values of ``key`` on the grid (ny, nx); NaN where missing."""
    out = np.full((ys.size, xs.size), np.nan)
    for r in rows:
        i, j = int(np.argmin(np.abs(xs - r["x"]))), int(np.argmin(np.abs(ys - r["y"])))
        value = r.get(key)
        out[j, i] = np.nan if value is None else float(value)
    return out


def _status_grid(rows: list[dict], xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    out = np.zeros((ys.size, xs.size), dtype=bool)
    for r in rows:
        if r["status"] == STATUS_NO_HOVER:
            out[int(np.argmin(np.abs(ys - r["y"]))), int(np.argmin(np.abs(xs - r["x"])))] = True
    return out


def _edges(c: np.ndarray) -> np.ndarray:
    step = c[1] - c[0] if c.size > 1 else 1.0
    return np.concatenate([c - step / 2, [c[-1] + step / 2]])


def _map_figure(
    xs: np.ndarray,
    ys: np.ndarray,
    values: np.ndarray,
    no_hover: np.ndarray,
    best: dict[str, Any] | None,
    title: str,
    label: str,
    stem: Path,
    log: bool,
) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    masked = np.ma.masked_invalid(values)
    if log:
        norm = LogNorm(vmin=max(np.nanmin(values), 1e-300), vmax=max(np.nanmax(values), 1e-300))
        mesh = ax.pcolormesh(_edges(xs), _edges(ys), masked, norm=norm, cmap="viridis")
    else:
        mesh = ax.pcolormesh(_edges(xs), _edges(ys), masked, cmap="viridis", vmin=0)
    fig.colorbar(mesh, ax=ax, label=label)
    if no_hover.any():
        hatched = np.ma.masked_where(~no_hover, np.ones(no_hover.shape))
        ax.pcolor(_edges(xs), _edges(ys), hatched, hatch="///", facecolor="none",
                  edgecolor="0.3", linewidth=0.0, label="no hover solution")  # fmt: skip
    ax.plot(*THESIS_CHOSEN_POSITION, marker="*", ms=14, mfc="w", mec="r", ls="none",
            label=f"thesis's choice {THESIS_CHOSEN_POSITION} m")  # fmt: skip
    if best is not None:
        ax.plot(best["x"], best["y"], marker="X", ms=11, mfc="orange", mec="k", ls="none",
                label=f"best design ({best['x']:.3f}, {best['y']:.3f}) m")  # fmt: skip
    ax.set_xlabel("electronics position $x_e$ [m] (design frame D)")
    ax.set_ylabel("electronics position $y_e$ [m] (design frame D)")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")
    ax.xaxis.set_major_locator(plt.MaxNLocator(5))
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7)
    fig.tight_layout()
    for suffix in (".png", ".pdf"):
        fig.savefig(stem.with_suffix(suffix), dpi=150)
    plt.close(fig)


def _versions() -> dict[str, str]:
    names = ("omnispin", "casadi", "numpy", "scipy", "control", "dask", "distributed", "pyarrow")
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _best(mc_rows: list[dict], sat_lookup: dict[tuple[float, float], dict]) -> dict | None:
    ok = [r for r in mc_rows if r["status"] == STATUS_OK]
    if not ok:
        return None
    best = min(
        ok, key=lambda r: (r["failures"], sat_lookup[(r["x"], r["y"])]["saturation_probability"])
    )
    sat = sat_lookup[(best["x"], best["y"])]
    return {
        "x": best["x"],
        "y": best["y"],
        "failures": best["failures"],
        "saturation_probability": sat["saturation_probability"],
        "log10_saturation_probability": sat["log10_saturation_probability"],
        "f_bar": sat["f_bar"],
        "mass": sat["mass"],
    }


def run(
    out_dir: Path, quick: bool = False, progress: bool = True, **options: Any
) -> dict[str, Any]:
    """Run the design study and write its figures, tables and summary into ``out_dir``.

    Parameters
    ----------
    out_dir
        Output directory (created).
    quick
        Coarse grids and fewer Monte Carlo vehicles (:data:`QUICK`).
    progress
        Show progress bars.
    **options
        ``scheduler`` (Dask scheduler address or ``None``), ``resume`` (skip finished
        designs), ``seed`` (study seed, default 0), ``workers`` (local processes),
        ``perturbation`` (fraction, default 0.05), ``vehicles`` (per Monte Carlo design).

    Returns
    -------
    dict
        The JSON summary (``docs/monospinner-design.md``).
    """
    start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = _config(quick, options)
    resume = bool(options.get("resume", False))
    check_resume(out_dir, asdict(config), resume)
    settings = DesignSettings()
    runner = {
        "seed": config.seed,
        "workers": options.get("workers"),
        "scheduler": options.get("scheduler"),
        "resume": resume,
        "progress": progress,
    }

    xs, ys = config.sat_axes()
    sat_tasks = saturation_tasks(config.sat_grid, settings)
    sat_columns = run_tasks(
        saturation_task, sat_tasks, out_dir / "saturation.jsonl",
        description="saturation grid (columns)", **runner,
    )  # fmt: skip
    sat_rows = [r for column in sat_columns.values() for r in column]
    _write_table(sat_rows, RECORD_KEYS, out_dir / "saturation")

    mx, my = config.mc_axes()
    mc_payload = {
        "settings": settings,
        "vehicles": config.vehicles,
        "perturbation": config.perturbation,
        "duration_s": config.duration_s,
        "failure_distance_m": config.failure_distance_m,
    }
    mc_tasks = [
        Task(f"mc-x{x:+.5f}-y{y:+.5f}", {**mc_payload, "x": float(x), "y": float(y)})
        for x in mx
        for y in my
    ]
    mc_rows = list(
        run_tasks(
            monte_carlo_task, mc_tasks, out_dir / "monte_carlo.jsonl",
            description="Monte Carlo designs", **runner,
        ).values()
    )  # fmt: skip
    mc_columns = ("x", "y", "status", "reason", "failures", "median_final_distance")
    _write_table(mc_rows, mc_columns, out_dir / "monte_carlo")

    # saturation probability at the Monte Carlo designs (for the best design's tie-break)
    mc_sat = evaluate_saturation_batch(np.array([[r["x"], r["y"]] for r in mc_rows]), settings)
    sat_lookup = {(r["x"], r["y"]): r for r in mc_sat}
    best = _best(mc_rows, sat_lookup)
    thesis = evaluate_saturation_batch(np.array([THESIS_CHOSEN_POSITION]), settings)[0]

    p_sat = np.power(10.0, _grid(sat_rows, xs, ys, "log10_saturation_probability"))
    _map_figure(
        xs, ys, p_sat, _status_grid(sat_rows, xs, ys), best,
        f"Probability of input saturation per control step ({len(sat_rows)} designs)",
        "saturation probability per step (log scale)", out_dir / "saturation_probability",
        log=True,
    )  # fmt: skip
    _map_figure(
        mx, my, _grid(mc_rows, mx, my, "failures"), _status_grid(mc_rows, mx, my), best,
        f"Failures among {config.vehicles} perturbed vehicles "
        f"(±{100 * config.perturbation:g} %, {config.duration_s:g} s, > "
        f"{config.failure_distance_m:g} m)",
        "number of failure cases", out_dir / "monte_carlo_failures", log=False,
    )  # fmt: skip

    ok_sat = [r for r in sat_rows if r["status"] == STATUS_OK]
    ok_mc = [r for r in mc_rows if r["status"] == STATUS_OK]
    summary = {
        "designs": len(sat_rows),
        "no_hover": sum(r["status"] == STATUS_NO_HOVER for r in sat_rows),
        "uncontrollable": sum(r["status"] == STATUS_UNCONTROLLABLE for r in sat_rows),
        "design_failed": sum(
            r["status"] not in (STATUS_OK, STATUS_NO_HOVER, STATUS_UNCONTROLLABLE) for r in sat_rows
        ),
        "best": best,
        "saturation_probability_min": min(
            (r["saturation_probability"] for r in ok_sat), default=None
        ),
        "log10_saturation_probability_min": min(
            (r["log10_saturation_probability"] for r in ok_sat), default=None
        ),
        "failures_min": min((r["failures"] for r in ok_mc), default=None),
        "failures_max": max((r["failures"] for r in ok_mc), default=None),
        "monte_carlo_designs": len(mc_rows),
        "monte_carlo_no_hover": sum(r["status"] == STATUS_NO_HOVER for r in mc_rows),
        "thesis_choice": {
            "x": THESIS_CHOSEN_POSITION[0],
            "y": THESIS_CHOSEN_POSITION[1],
            "status": thesis["status"],
            "mass": thesis["mass"],
            "f_bar": thesis["f_bar"],
            "saturation_probability": thesis["saturation_probability"],
            "log10_saturation_probability": thesis["log10_saturation_probability"],
        },
        "config": asdict(config),
        "quick": quick,
        "settings": settings.to_dict(),
        "versions": _versions(),
        "scheduler": options.get("scheduler"),
        "elapsed_s": time.perf_counter() - start,
        "files": sorted(p.name for p in out_dir.iterdir() if p.name != "summary.json")
        + ["summary.json"],
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary
