"""GP-compensated wrench optimisation of the Omav (Part B1 section 6, Table 5.1, Figs. 5.3-5.6).

``omnispin study omav-compensation [--plant nominal|default|severe|MODULE:FUNCTION]`` runs the
thesis's experiments on the simulated vehicle:

1. **Learning and Table 5.1.** Training flights along the pitching trajectory with sinusoidal
   excitation, the IMU-measured mismatch, 100 k-medoid points, three torque GPs; on a
   validation flight the mean and std of ``|M_cmd - M_meas|`` and ``|M_pred - M_meas|``
   (``torque_prediction.png``, Fig. 5.3, with the 3-sigma band).
2. **Pitching, Fig. 5.4.** The pitching trajectory flown 10 times (noise seeds) with and
   without compensation, attitude integral gain 0.3; box plots of ``|e_R|`` per body axis
   (``pitch_boxplot.png``).
3. **Figure-8, Fig. 5.5.** A second model from the 70-degree tilt sweep with excitation on all
   three axes (200 points); the 63-degree figure-8 with and without compensation, integral
   gains zero (``figure8_tracking.png``).
4. **Roll step, Fig. 5.6.** A 40-degree roll step from hover, far from the pitching data of
   model 1, with and without the uncertainty filter (5.19)-(5.20) (``roll_step.png``).

The compensator is :class:`omnispin.solvers.compensation.GPCompensator` running the generated
C solver (what a flight computer runs). Its filter threshold is set from the model: the
geometric mean of the largest (over the outputs) median posterior standard deviation at the
training data and the smallest prior standard deviation ``sqrt(sf^2 + s^2)`` (the thesis chose
its constants heuristically); the sigmoid's slope takes beta from 0.1 to 0.9 over half of the
gap between the two.

Each section's result is written as it finishes (``SECTION.json``, the models as ``.npz``);
with ``--resume`` a rerun skips what is there. The summary's reductions are fractions (0.6
means 60 % lower).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.solvers.compensation import CompensatorSettings, GPCompensator  # noqa: E402
from omnispin.symbolic.gp import GPModel  # noqa: E402
from omnispin.symbolic.omav import WRENCH  # noqa: E402
from omnispin.toolbox.omav import (  # noqa: E402
    ControllerGains,
    GeometricController,
    OmavParams,
    SimulationConfig,
    SimulationLog,
    fly,
    simulate,
    trajectory,
)
from omnispin.toolbox.omav.measured_wrench import measured_wrench  # noqa: E402
from omnispin.toolbox.omav.mismatch_learning import (  # noqa: E402
    filter_settings,
    learn_mismatch,
    prediction_errors,
    training_data,
)
from omnispin.toolbox.omav.plant import load_plant  # noqa: E402
from omnispin.toolbox.omav.trajectories import excited  # noqa: E402
from omnispin.toolbox.study_runner import cached_section, check_resume  # noqa: E402
from tqdm import tqdm  # noqa: E402

__all__ = ["AXES", "THESIS", "TITLE", "report", "run"]

TITLE = "GP-compensated wrench optimisation of the Omav (Part B1 section 6)"

#: The thesis's numbers, for the report.
THESIS = {
    "prediction_error_reduction": (0.62, 0.70, 0.74),
    "pitch_medians_nominal_rad": (0.07, 0.087),
    "pitch_medians_compensated_rad": (0.04, 0.03),
    "figure8_tracking_reduction": (0.945, 0.879, 0.837),
}
AXES = ("x", "y", "z")


def _gains(integral: float) -> ControllerGains:
    return ControllerGains(attitude_integral_gain=integral, position_integral_gain=0.0)


def _model(out_dir: Path, name: str, resume: bool, fit: Callable[[], GPModel]) -> GPModel:
    path = out_dir / f"{name}.npz"
    if resume and path.exists():
        return GPModel.load(path)
    model = fit()
    model.save(path)
    return model


def _abs_attitude_error(logs: list[SimulationLog]) -> np.ndarray:
    return np.abs(np.concatenate([log.attitude_error() for log in logs]))


def _rms(log: SimulationLog) -> np.ndarray:
    return np.sqrt(np.mean(log.attitude_error() ** 2, axis=0))


def run(
    out_dir: Path,
    quick: bool = False,
    progress: bool = True,
    *,
    plant: str = "default",
    seed: int = 0,
    resume: bool = False,
) -> dict[str, Any]:
    """Run the four experiments; write figures and section files; return the summary."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    check_resume(out_dir, {"quick": quick, "plant": plant, "seed": seed}, resume)
    params = OmavParams.reference()
    true_plant = load_plant(plant, params, seed=0)
    config = SimulationConfig()
    repeats = 4 if quick else 10
    restarts = 1 if quick else 3
    bar = tqdm(total=6, desc="omav-compensation", disable=not progress)

    # 1. learning along the pitching trajectory, Table 5.1
    pitch = trajectory("pitch")
    data = training_data(params, excited(pitch), plant=true_plant, seeds=(seed, seed + 1,
                         seed + 2), config=config)  # fmt: skip
    pitch_model = _model(out_dir, "model_pitch", resume,
                         lambda: learn_mismatch(data, n_points=100, restarts=restarts, seed=seed))
    bar.update()
    settings = filter_settings(pitch_model, data.wrench_cmd)
    validation = simulate(params, pitch, plant=true_plant, config=config.replace(seed=seed + 50))
    table = cached_section(out_dir / "table_5_1.json", resume,
                    lambda: prediction_errors(pitch_model, measured_wrench(validation, params)))
    _plot_prediction(pitch_model, measured_wrench(validation, params), out_dir)
    bar.update()

    # 2. pitching with and without compensation, Fig. 5.4
    def pitching() -> dict:
        seeds = [seed + 100 + k for k in range(repeats)]
        common = dict(plant=true_plant, config=config)
        nominal = fly(params, pitch, seeds=seeds,
                      controller=GeometricController(params, _gains(0.3)), **common)
        compensated = fly(params, pitch, seeds=seeds,
                          controller=GeometricController(params, _gains(0.3)),
                          compensator=GPCompensator(pitch_model, settings, backend="c"), **common)
        e_nom, e_comp = _abs_attitude_error(nominal), _abs_attitude_error(compensated)
        _plot_boxes(e_nom, e_comp, out_dir)
        m_nom, m_comp = np.median(e_nom, axis=0), np.median(e_comp, axis=0)
        return {"flights": repeats, "median_nominal_rad": m_nom.tolist(),
                "median_compensated_rad": m_comp.tolist(),
                "median_reduction": (1.0 - m_comp / m_nom).tolist()}  # fmt: skip

    pitching_result = cached_section(out_dir / "pitching.json", resume, pitching)
    bar.update()

    # 3. tilt sweep model, figure-8 without integral action, Fig. 5.5
    sweep_data = training_data(params, excited(trajectory("tilt-sweep")), plant=true_plant,
                               seeds=(seed + 3, seed + 4), config=config)  # fmt: skip
    sweep_model = _model(out_dir, "model_sweep", resume,
                         lambda: learn_mismatch(sweep_data, n_points=200, restarts=restarts,
                                                seed=seed))  # fmt: skip
    bar.update()

    def figure8() -> dict:
        eight = trajectory("figure8")
        sweep_settings = filter_settings(sweep_model, sweep_data.wrench_cmd)
        common = dict(plant=true_plant, config=config.replace(seed=seed + 200))
        nominal = simulate(params, eight, controller=GeometricController(params, _gains(0.0)),
                           **common)  # fmt: skip
        compensated = simulate(params, eight, controller=GeometricController(params, _gains(0.0)),
                               compensator=GPCompensator(sweep_model, sweep_settings, backend="c"),
                               **common)  # fmt: skip
        _plot_figure8(nominal, compensated, out_dir)
        rms_nom, rms_comp = _rms(nominal), _rms(compensated)
        return {"rms_nominal_rad": rms_nom.tolist(), "rms_compensated_rad": rms_comp.tolist(),
                "reduction": (1.0 - rms_comp / rms_nom).tolist(),
                "diverged": [nominal.diverged, compensated.diverged]}  # fmt: skip

    figure8_result = cached_section(out_dir / "figure8.json", resume, figure8)
    bar.update()

    # 4. roll step far from the pitching data, Fig. 5.6
    def roll_step() -> dict:
        step = trajectory("roll-step")
        runs = {}
        for name, use_filter in (("with_filter", True), ("without_filter", False)):
            chosen = settings if use_filter else settings.replace(sigma_threshold=1e9)
            compensator = GPCompensator(pitch_model, chosen, backend="c")
            trace = _Recording(compensator)
            log = simulate(params, step, plant=true_plant, compensator=trace,
                           controller=GeometricController(params, _gains(0.3)),
                           config=config.replace(seed=seed + 300))  # fmt: skip
            runs[name] = (log, trace)
        _plot_roll_step(runs, settings, out_dir)
        out = {"sigma_threshold": settings.sigma_threshold,
               "sigmoid_slope": settings.sigmoid_slope}  # fmt: skip
        for name, (log, trace) in runs.items():
            last_second = int(round(1.0 / config.dt_control))
            final = None if log.diverged else np.abs(log.attitude_error()[-last_second:]).max(0)
            out[name] = {
                "diverged": log.diverged,
                "peak_attitude_error_rad": np.abs(log.attitude_error()).max(axis=0).tolist(),
                "final_attitude_error_rad": None if final is None else final.tolist(),
                "sigma_max": float(np.max(trace.sigma)),
            }
        return out

    roll = cached_section(out_dir / "roll_step.json", resume, roll_step)
    bar.update()
    bar.close()

    def stable(run: dict) -> bool:
        """Not diverged, and the step's attitude error decays to under half its peak."""
        return bool(
            not run["diverged"]
            and max(run["final_attitude_error_rad"]) < 0.5 * max(run["peak_attitude_error_rad"])
        )

    return {
        "plant": plant,
        "prediction_error_reduction": table["reduction"],
        "table_5_1": table,
        "pitch_median_reduction": pitching_result["median_reduction"],
        "pitching": pitching_result,
        "figure8_tracking_reduction": figure8_result["reduction"],
        "figure8": figure8_result,
        "roll_step": {
            "stable_with_filter": stable(roll["with_filter"]),
            "stable_without_filter": stable(roll["without_filter"]),
            "sigma_max": [roll["with_filter"]["sigma_max"], roll["without_filter"]["sigma_max"]],
            **roll,
        },
        "filter": settings.as_dict(),
        "models": {"pitch_points": int(pitch_model.n_points),
                   "sweep_points": int(sweep_model.n_points)},  # fmt: skip
        "thesis": THESIS,
    }


class _Recording:
    """A compensator that records the standard deviation and beta of each call."""

    def __init__(self, compensator: GPCompensator) -> None:
        self.compensator = compensator
        self.sigma: list[float] = []
        self.beta: list[float] = []
        self.delta_w: list[np.ndarray] = []

    def reset(self) -> None:
        self.compensator.reset()
        self.sigma, self.beta, self.delta_w = [], [], []

    def __call__(self, wrench_des: np.ndarray) -> np.ndarray:
        out = self.compensator(wrench_des)
        self.sigma.append(self.compensator.sigma)
        self.beta.append(self.compensator.beta)
        self.delta_w.append(self.compensator.delta_w.copy())
        return out


def _plot_prediction(model: GPModel, measured: Any, out_dir: Path) -> None:
    torque = WRENCH["M"]
    mean, var = model.predict(measured.wrench_cmd)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for k, ax in enumerate(axes):
        cmd = measured.wrench_cmd[:, torque][:, k]
        ax.plot(measured.t, cmd, color="0.5", label="M_cmd (nominal model)")
        ax.plot(measured.t, measured.wrench_meas[:, torque][:, k], "k", lw=0.8, label="M_meas")
        column = list(model.output_index).index(torque.start + k)
        pred = cmd + mean[:, column]
        band = 3.0 * np.sqrt(var[:, column])
        ax.plot(measured.t, pred, "C0", label="M_pred (learned model)")
        ax.fill_between(measured.t, pred - band, pred + band, color="C0", alpha=0.25,
                        label="3 sigma")  # fmt: skip
        ax.set_ylabel(f"M_{AXES[k]} [N m]")
        ax.grid(True)
    fig.suptitle("Validation flight: commanded, measured and predicted torque (Fig. 5.3)")
    axes[0].legend(fontsize=8, ncol=4, loc="lower center", bbox_to_anchor=(0.5, 1.0),
                   frameon=False)  # above the panel: M_cmd's peak fills its top right
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out_dir / "torque_prediction.png", dpi=120)
    plt.close(fig)


def _plot_boxes(nominal: np.ndarray, compensated: np.ndarray, out_dir: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    data, labels = [], []
    for k in range(3):
        data += [nominal[:, k], compensated[:, k]]
        labels += [f"{AXES[k]} nominal", f"{AXES[k]} compensated"]
    box = ax.boxplot(data, showfliers=False, patch_artist=True)
    for k, patch in enumerate(box["boxes"]):
        patch.set_facecolor("0.8" if k % 2 == 0 else "C0")
    ax.set_xticks(range(1, 7), labels, rotation=20)
    ax.set_ylabel("|e_R| [rad]")
    ax.set_title("Pitching trajectory, repeated flights (Fig. 5.4)")
    ax.grid(axis="y")
    fig.tight_layout()
    fig.savefig(out_dir / "pitch_boxplot.png", dpi=120)
    plt.close(fig)


def _plot_figure8(nominal: SimulationLog, compensated: SimulationLog, out_dir: Path) -> None:
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for k, ax in enumerate(axes):
        ax.plot(nominal.t, nominal.attitude_error()[:, k], "0.5", label="without compensation")
        ax.plot(compensated.t, compensated.attitude_error()[:, k], "C0", label="with compensation")
        ax.set_ylabel(f"e_R,{AXES[k]} [rad]")
        ax.grid(True)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Figure-8 up to 63 degrees, integral gains zero (Fig. 5.5)")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out_dir / "figure8_tracking.png", dpi=120)
    plt.close(fig)


def _plot_roll_step(runs: dict, settings: CompensatorSettings, out_dir: Path) -> None:
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for col, (name, (log, trace)) in enumerate(runs.items()):
        t = log.t[: len(trace.sigma)]
        axes[0, col].plot(t, trace.sigma[: t.size], "C3", label="sigma (largest std)")
        axes[0, col].axhline(settings.sigma_threshold, color="k", ls="--", label="sigma_th")
        axes[0, col].set_title(name.replace("_", " "))
        dw = np.array(trace.delta_w)[: t.size, WRENCH["M"]]
        for k in range(3):
            axes[1, col].plot(t, dw[:, k], label=f"dW_M{AXES[k]}")
            axes[2, col].plot(log.t, log.attitude_error()[:, k], label=f"e_R,{AXES[k]}")
        axes[0, col].set_ylabel("sigma [N m]")
        axes[1, col].set_ylabel("dW [N m]")
        axes[2, col].set_ylabel("e_R [rad]")
        axes[2, col].set_xlabel("time [s]")
        for ax in axes[:, col]:
            ax.grid(True)
    for ax in axes[:, -1]:  # beside the panels, the same labels in both columns
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle("40-degree roll step, model learned on pitching (Fig. 5.6)")
    fig.tight_layout()
    fig.savefig(out_dir / "roll_step.png", dpi=120)
    plt.close(fig)


def report(summary: dict[str, Any]) -> str:
    """The main numbers beside the thesis's."""
    def pct(values: list[float]) -> str:
        return ", ".join(f"{100 * v:.1f} %" for v in values)

    roll = summary["roll_step"]
    return "\n".join([
        f"plant: {summary['plant']}",
        "torque prediction error reduction (Table 5.1): "
        f"{pct(summary['prediction_error_reduction'])} (thesis 62, 70, 74 %)",
        f"pitching |e_R| median reduction (Fig. 5.4): {pct(summary['pitch_median_reduction'])}"
        " (thesis x 43 %, y 65 %)",
        f"figure-8 attitude RMS reduction (Fig. 5.5): {pct(summary['figure8_tracking_reduction'])}"
        " (thesis 94.5, 87.9, 83.7 %)",
        f"roll step (Fig. 5.6): stable with filter {roll['stable_with_filter']}, without "
        f"{roll['stable_without_filter']}; largest sigma {roll['sigma_max'][0]:.3f} N m "
        f"(threshold {roll['sigma_threshold']:.3f})",
    ])  # fmt: skip
