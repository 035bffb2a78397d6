"""Take-off from the rotating platform and hand launch (Part A, section 7; Figs. 4.8, 4.9).

``omnispin study monospinner-flight`` flies the reference Monospinner in the nonlinear
closed-loop simulation (:mod:`omnispin.toolbox.monospinner.closed_loop`) through the two
experiments of the thesis and writes ``takeoff.png`` (Fig. 4.8 analog),
``takeoff_height.png`` (the steady height offset of a mismatched vehicle with and without
integral action) and ``hand_launch.png`` (Fig. 4.9 analog). JSON keys are documented in
``docs/cli.md``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from omnispin.symbolic.monospinner import INERTIAL_LAYOUT  # noqa: E402
from omnispin.toolbox.monospinner.control import NoiseModel, design_controller  # noqa: E402
from omnispin.toolbox.monospinner.flight import (  # noqa: E402
    STEP_TIME,
    flight_summary,
    hand_launch,
    takeoff,
)
from omnispin.toolbox.monospinner.params import MonospinnerParams  # noqa: E402
from omnispin.toolbox.plotting.monospinner import plot_flight  # noqa: E402

__all__ = ["INTEGRAL_WEIGHT", "MASS_MISMATCH", "TITLE", "run"]

TITLE = "Monospinner take-off from the platform and hand launch (Figs. 4.8, 4.9)"

#: The mismatched vehicle of the height-offset comparison: 1 % heavier than the nominal one
#: the controller was designed for (an unmodelled payload such as motion-capture markers).
MASS_MISMATCH = 1.01
#: Weight of the height integral [m^-2 s^-3], see
#: :func:`omnispin.toolbox.monospinner.control.integral_gains`.
INTEGRAL_WEIGHT = 0.3


def run(out_dir: Path, quick: bool = False, progress: bool = True, seed: int = 0) -> dict:
    """Fly both scenarios on the reference vehicle and write the figures.

    Parameters
    ----------
    out_dir
        Output directory (created).
    quick
        Shorter take-off flight (20 s instead of 25 s).
    progress
        Unused (the two flights take seconds).
    seed
        Noise seed.

    Returns
    -------
    dict
        The JSON summary (``docs/cli.md``).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    seed = int(seed)
    params = MonospinnerParams.reference()
    design = design_controller(params)
    end = 20.0 if quick else 25.0

    take = takeoff(design, params, end_time=end, seed=seed)
    ph = take.platform
    plot_flight(
        take, out_dir / "takeoff.png",
        "Take-off from the rotating platform (reference vehicle, simulation)",
        ((ph.release_time, " control on, take-off"), (STEP_TIME, " 1 m step in y")),
    )  # fmt: skip

    heavy = params.replace(mass=params.mass * MASS_MISMATCH, name="heavier")
    plain = takeoff(design, heavy, end_time=end, seed=seed)
    integral = takeoff(design, heavy, end_time=end, seed=seed, integral_weight=INTEGRAL_WEIGHT)
    fig, ax = plt.subplots(figsize=(9, 4))
    for res, label in ((plain, "LQR (4.44)"), (integral, "LQR + height integral")):
        ax.plot(res.flight.t, res.flight.plant[:, 0, INERTIAL_LAYOUT.index("s_z")], label=label)
    ax.plot(plain.flight.t, plain.flight.s_ref[:, 0, 2], "k--", lw=1, label="z_ref")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("height z [m]")
    ax.set_title(f"Height after take-off, vehicle {100 * (MASS_MISMATCH - 1):.0f} % heavier "
                 "than the controller's model")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_dir / "takeoff_height.png", dpi=110)
    plt.close(fig)

    hand = hand_launch(design, params, seed=seed, duration=8.0 if quick else 10.0)
    plot_flight(
        hand, out_dir / "hand_launch.png",
        "Hand launch: body rates 30 % and roll/pitch 20 deg off hover (simulation)",
        ((0.0, " release, control on"),),
    )  # fmt: skip
    # the same throw with the filter designed for the actuator noise alone
    no_model_error = NoiseModel(model_error_attitude=0.0, model_error_rates=0.0)
    hand_plain = hand_launch(
        design_controller(params, noise=no_model_error), params, seed=seed,
        duration=8.0 if quick else 10.0,
    )
    takeoff_summary = flight_summary(take, design)
    takeoff_summary.update(
        release_time_s=ph.release_time,
        spin_rate_at_release_rad_s=float(ph.spin_rate[-1]),
        omega_bar_rad_s=design.lin.omega_bar,
        mismatched_mass_factor=MASS_MISMATCH,
        mismatched_height_offset_m=plain.height_offset,
        mismatched_height_offset_with_integral_m=integral.height_offset,
        mismatched_recovered=plain.recovered,
        mismatched_recovered_with_integral=integral.recovered,
    )
    return {
        "vehicle": params.name,
        "seed": seed,
        "takeoff": takeoff_summary,
        "hand_launch": flight_summary(hand, design),
        "hand_launch_filter_without_model_error": flight_summary(hand_plain, design),
        "figures": ["takeoff.png", "takeoff_height.png", "hand_launch.png"],
    }
