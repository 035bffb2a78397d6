"""Identify the reference Monospinner's unstated parameters from the thesis's numbers.

``omnispin study monospinner-fit`` fits r_P (x, y), K_d, kappa and I_P (see
:mod:`omnispin.solvers.identification`) to the hover body rates (4.60) and the attitude-rate block
A_S^C of (4.56), then runs the forward analysis on the fitted vehicle and compares it with
every other number the thesis gives: thrust (4.61), radius and speed (4.59), and the spectrum
of A_c. It writes ``monospinner_fitted.toml`` (the file shipped as the reference vehicle),
``summary.json`` and ``fit.png``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.solvers.identification import FITTED, FitData, fit_parameters  # noqa: E402
from omnispin.symbolic.monospinner import PARAMETER_BLOCKS, PARAMETERS  # noqa: E402
from omnispin.toolbox.monospinner.analysis import (  # noqa: E402
    THESIS_A_S,
    THESIS_OMEGA_BODY,
    THESIS_RADIUS,
    THESIS_SPECTRUM,
    THESIS_SPEED,
    THESIS_THRUST,
    analysis_summary,
    analyze,
)
from omnispin.toolbox.monospinner.params import MonospinnerParams  # noqa: E402

__all__ = [
    "AIR_DENSITY",
    "GRAVITY",
    "HOVER_THRUST_FRACTION",
    "PROP_DIAMETER",
    "PROP_THRUST_COEFFICIENT_CT",
    "THESIS_INERTIA",
    "THESIS_MASS",
    "THESIS_MOTOR_TIME_CONSTANT",
    "THRUST_COEFFICIENT",
    "TITLE",
    "fitted_vehicle",
    "known_parameters",
    "run",
]

TITLE = "Identification of the reference Monospinner's unstated parameters"

#: Thesis values (Part A, section 6); its published analysis of the vehicle is in
#: :mod:`omnispin.toolbox.monospinner.analysis` (``THESIS_OMEGA_BODY``, ...).
THESIS_MASS = 0.208  # kg
THESIS_INERTIA = np.array(
    [[103e-5, 15e-5, 13e-5], [15e-5, 307e-5, 4e-5], [13e-5, 4e-5, 400e-5]]
)  # (4.55) [kg m^2]
#: tau_mot from the eigenvalue -13.33 = -1/tau_mot of (4.56).
THESIS_MOTOR_TIME_CONSTANT = 0.075
#: Hover at about 75 % of the maximum thrust (section 5.2).
HOVER_THRUST_FRACTION = 0.75
GRAVITY = 9.81

#: kappa_f from propeller data: C_T rho D^4 / (4 pi^2) for the GEMFAN 8045 of Table 4.1, with a
#: static thrust coefficient C_T = 0.10 typical of 8x4.5 inch propellers, rho = 1.2 kg/m^3 and
#: D = 8 in. Not identifiable from the thesis's numbers (see omnispin.solvers.identification).
PROP_THRUST_COEFFICIENT_CT = 0.10
AIR_DENSITY = 1.2
PROP_DIAMETER = 8 * 0.0254
THRUST_COEFFICIENT = PROP_THRUST_COEFFICIENT_CT * AIR_DENSITY * PROP_DIAMETER**4 / (4 * math.pi**2)


def known_parameters() -> np.ndarray:
    """Parameter vector with the stated and chosen values; the fitted entries are zero.

    Examples
    --------
    The zero entries are the fitted ones and ``r_P_z`` (chosen 0); the stated and chosen
    entries are the shipped reference vehicle's:

    >>> import numpy as np
    >>> from omnispin.solvers.identification import FITTED
    >>> from omnispin.symbolic.monospinner import PARAMETERS
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> p = known_parameters()
    >>> p.shape, [PARAMETERS[i] for i in np.flatnonzero(p == 0.0)]
    ((18,), ['r_P_x', 'r_P_y', 'r_P_z', 'K_d_xx', 'K_d_yy', 'K_d_zz', 'kappa', 'I_P'])
    >>> fitted = [PARAMETERS.index(name) for name, *_ in FITTED]
    >>> known = np.setdiff1d(np.arange(p.size), fitted)
    >>> bool(np.array_equal(p[known], MonospinnerParams.reference().vector()[known]))
    True
    >>> float(p[PARAMETERS.index("mass")]), round(float(p[PARAMETERS.index("kappa_f")]) * 1e6, 3)
    (0.208, 5.182)
    """
    i = THESIS_INERTIA
    values = {
        "mass": THESIS_MASS,
        "I_xx": i[0, 0], "I_yy": i[1, 1], "I_zz": i[2, 2],
        "I_xy": i[0, 1], "I_xz": i[0, 2], "I_yz": i[1, 2],
        "r_P_z": 0.0,  # not identifiable, does not enter the dynamics
        "kappa_f": THRUST_COEFFICIENT,
        "gravity": GRAVITY,
        "tau_mot": THESIS_MOTOR_TIME_CONSTANT,
    }  # fmt: skip
    return np.array([values.get(name, 0.0) for name in PARAMETERS])


def fitted_vehicle(n_starts: int = 12, seed: int = 0) -> tuple[MonospinnerParams, Any]:
    """Run the fit and return the fitted vehicle with its provenance, and the fit result.

    Examples
    --------
    Four starts already find the shipped reference vehicle, whose hover body rates are
    within 0.04 rad/s of the thesis's (4.60):

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> from omnispin.toolbox.monospinner.analysis import THESIS_OMEGA_BODY
    >>> vehicle, fit = fitted_vehicle(n_starts=4)
    >>> reference = MonospinnerParams.reference()
    >>> bool(np.allclose(vehicle.vector(), reference.vector(), rtol=1e-6, atol=0))
    True
    >>> vehicle.max_thrust, len(fit.costs), bool(np.isclose(fit.cost, min(fit.costs)))
    (2.8267, 4, True)
    >>> bool(np.max(np.abs(fit.omega_body - THESIS_OMEGA_BODY)) < 0.04)
    True
    """
    fit = fit_parameters(
        known_parameters(), FitData(THESIS_OMEGA_BODY, THESIS_A_S), n_starts=n_starts, seed=seed
    )
    p = fit.p
    residual_A = fit.A_S - THESIS_A_S
    provenance = {
        "stated": "mass_kg and inertia_kg_m2 from (4.55); motor_time_constant_s from the "
        "eigenvalue -13.33 = -1/tau_mot of (4.56); max_thrust_N = hover thrust (4.61) / 0.75 "
        "(hover at about 75 % of the maximum, section 5.2)",
        "chosen": f"thrust_coefficient_N_s2 = C_T rho D^4/(4 pi^2) with C_T = "
        f"{PROP_THRUST_COEFFICIENT_CT}, rho = {AIR_DENSITY} kg/m^3, D = 8 in (GEMFAN 8045); "
        "prop_position_m[2] = 0 (does not enter the dynamics)",
        "fitted": "prop_position_m[0:2], drag_coefficients_N_m_s2, torque_ratio_m, "
        "prop_inertia_kg_m2: weighted least squares to the hover body rates (4.60) and the "
        "A_S^C block of (4.56) subject to the hover conditions (4.10)-(4.12); "
        "omnispin study monospinner-fit",
        "fit_cost": fit.cost,
        "fit_max_abs_residual_A_S": float(np.max(np.abs(residual_A))),
        "fit_max_abs_residual_omega_rad_s": float(
            np.max(np.abs(fit.omega_body - THESIS_OMEGA_BODY))
        ),
    }
    v = PARAMETER_BLOCKS.split(p)
    vehicle = MonospinnerParams(
        mass=float(v["mass"][0]),
        inertia=THESIS_INERTIA,
        prop_position=v["r_P"],
        drag_coefficients=v["K_d"],
        torque_ratio=float(v["kappa"][0]),
        thrust_coefficient=float(v["kappa_f"][0]),
        prop_inertia=float(v["I_P"][0]),
        gravity=float(v["gravity"][0]),
        motor_time_constant=float(v["tau_mot"][0]),
        max_thrust=round(THESIS_THRUST / HOVER_THRUST_FRACTION, 4),
        name="monospinner-reference",
        provenance=provenance,
    )
    return vehicle, fit


def _plot(fit: Any, path: Path) -> None:
    labels = [f"A_S[{i},{j}]" for i in range(3) for j in range(3)]
    labels += ["p_B", "q_B", "r_B"]
    thesis = np.r_[THESIS_A_S.ravel(), THESIS_OMEGA_BODY]
    model = np.r_[fit.A_S.ravel(), fit.omega_body]
    x = np.arange(len(labels))
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax1.bar(x - 0.2, thesis, 0.4, label="thesis (4.56), (4.60)")
    ax1.bar(x + 0.2, model, 0.4, label="fitted model")
    ax1.set_ylabel("value [1/s or rad/s]")
    ax1.legend()
    ax1.set_title("Reference Monospinner: fitted model vs. thesis")
    ax2.bar(x, model - thesis, 0.5, color="tab:red")
    ax2.axhline(0.0, color="k", lw=0.8)
    ax2.set_ylabel("model - thesis")
    ax2.set_xticks(x, labels, rotation=45, ha="right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(out_dir: Path, quick: bool = False, progress: bool = True) -> dict[str, Any]:
    """Fit, write the parameter file and figure, and return the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    vehicle, fit = fitted_vehicle(n_starts=4 if quick else 16)
    vehicle.to_toml(
        out_dir / "monospinner_fitted.toml",
        header="Reference Monospinner (thesis Part A, section 6).\n"
        "Written by `omnispin study monospinner-fit`; see [provenance].",
    )
    _plot(fit, out_dir / "fit.png")
    forward = analysis_summary(analyze(vehicle))
    eig = np.array([complex(*z) for z in forward["eigenvalues"]])
    spectrum_error = [float(np.min(np.abs(eig - lam))) for lam in THESIS_SPECTRUM]
    return {
        "fitted": fit.fitted,
        "fit_cost": fit.cost,
        "fit_costs_all_starts": list(fit.costs),
        "A_S_model": fit.A_S.tolist(),
        "A_S_thesis": THESIS_A_S.tolist(),
        "A_S_max_abs_residual": float(np.max(np.abs(fit.A_S - THESIS_A_S))),
        "forward": {
            "omega_body": forward["hover"]["omega_body"],
            "thrust": forward["hover"]["thrust"],
            "radius": forward["hover"]["radius"],
            "speed": forward["hover"]["speed"],
            "spectrum_max_distance": max(spectrum_error),
            "augmented_controllable": forward["augmented_controllable"],
        },
        "thesis": {
            "omega_body": THESIS_OMEGA_BODY.tolist(),
            "thrust": THESIS_THRUST,
            "radius": THESIS_RADIUS,
            "speed": THESIS_SPEED,
        },
        "parameter_file": str(out_dir / "monospinner_fitted.toml"),
        "fitted_names": [name for name, *_ in FITTED],
    }
