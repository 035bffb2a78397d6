"""Identification of the Monospinner parameters the thesis does not state (an NLP).

The thesis gives m, I_B (4.55), the hover body rates (4.60), the hover thrust (4.61) and the
linearized system (4.56), whose attitude-rate block A_S^C survives the extraction (see
``docs/monospinner.md``). It does not give r_P, K_d, kappa, kappa_f or I_P. They are found by a
weighted least-squares fit of the model's own hover body rates and A_S^C to the thesis's,
subject to the model's hover conditions (4.10)-(4.12), solved with CasADi's IPOPT interface
from several starting points.

What is and is not identifiable from these data:

* ``r_P,z`` does not enter the dynamics (the thrust is along z), so it is fixed.
* ``kappa_f`` only sets the propeller speed; the gyroscopic term depends on the propeller's
  angular momentum ``I_P w_P = I_P sqrt(f_P / kappa_f)``, so only ``I_P / sqrt(kappa_f)`` is
  identifiable. ``kappa_f`` is fixed from propeller data and ``I_P`` is fitted.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.monospinner import (
    HOVER_BLOCKS,
    N_PARAMETERS,
    PARAMETERS,
    hover_residual,
    linearization,
)

__all__ = [
    "FITTED",
    "FitData",
    "FitResult",
    "fit_parameters",
]

#: The fitted parameters, in the order of the decision vector, with their scales and bounds.
FITTED: tuple[tuple[str, float, float, float], ...] = (
    # name, scale, lower, upper
    ("r_P_x", 0.1, -0.3, 0.3),  # |r_P| below the ~15 cm half-size of the vehicle
    ("r_P_y", 0.1, -0.3, 0.3),
    ("K_d_xx", 1e-4, 0.0, 2e-3),
    ("K_d_yy", 1e-4, 0.0, 2e-3),
    ("K_d_zz", 1e-4, 0.0, 2e-3),
    ("kappa", 1e-2, 0.0, 0.05),  # the text: "of the order of 1.5 cm"
    ("I_P", 1e-5, 0.0, 1e-4),
)


#: The fit's data vector: the hover body rates, ``A_S^C`` row-major, the weight.
_DATA = Layout(("omega", 3), ("A_S", 9), "sigma")


@dataclass(frozen=True)
class FitData:
    """The thesis values the fit matches, with their standard deviations.

    Examples
    --------
    The thesis's hover body rates (4.60) and ``A_S^C`` block of (4.56):

    >>> from omnispin.toolbox.monospinner.analysis import THESIS_A_S, THESIS_OMEGA_BODY
    >>> data = FitData(THESIS_OMEGA_BODY, THESIS_A_S)
    >>> data.omega_body.tolist(), data.A_S.shape, data.sigma
    ([6.62, -2.04, 24.69], (3, 3), 0.01)
    """

    omega_body: np.ndarray  #: (4.60) [rad/s]
    A_S: np.ndarray  #: attitude-rate block of (4.56)
    sigma: float = 0.01  #: weight: one unit of the last printed digit


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_parameters`.

    Examples
    --------
    One start on data of the reference Monospinner's own model: the fitted values are the
    entries of ``p`` named in :data:`FITTED`, and the fit reproduces the hover rates:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import linearization
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> from omnispin.solvers.hover import solve_hover
    >>> vehicle = MonospinnerParams.reference()
    >>> p = vehicle.vector()
    >>> omega = solve_hover(p, vehicle.drag_law).omega_body
    >>> A_S = np.asarray(linearization(vehicle.drag_law)(p=p, omega_bar_B=omega)["A_S"])
    >>> fit = fit_parameters(p, FitData(omega, A_S), vehicle.drag_law, n_starts=1)
    >>> list(fit.fitted) == [name for name, *_ in FITTED]
    True
    >>> all(fit.fitted[name] == fit.p[PARAMETERS.index(name)] for name in fit.fitted)
    True
    >>> fit.cost < 1e-4, len(fit.costs), fit.A_S.shape
    (True, 1, (3, 3))
    >>> bool(np.allclose(fit.omega_body, omega, atol=1e-4))
    True
    """

    p: np.ndarray  #: full parameter vector with the fitted values
    fitted: dict[str, float]
    omega_body: np.ndarray  #: the model's hover body rates at the optimum
    A_S: np.ndarray  #: the model's A_S^C at the optimum
    cost: float
    status: str
    costs: tuple[float, ...]  #: optimal cost from every start (shows local minima)


@cache
def _fit_nlp(drag_law: str) -> tuple[ca.Function, ca.Function]:
    """Build the fit NLP once: decision ``(theta_scaled, omega)``, parameters ``(p0, data)``."""
    n_fit = len(FITTED)
    theta = ca.MX.sym("theta", n_fit)
    omega = ca.MX.sym("omega", 3)
    p0 = ca.MX.sym("p0", N_PARAMETERS)
    data_vector = ca.MX.sym("data", _DATA.size)
    data = _DATA.split(data_vector)
    index = [PARAMETERS.index(name) for name, *_ in FITTED]
    scale = ca.DM([s for _, s, _, _ in FITTED])
    entries = [p0[i] for i in range(N_PARAMETERS)]
    for k, i in enumerate(index):
        entries[i] = theta[k] * scale[k]
    p = ca.vertcat(*entries)
    lin = linearization(drag_law)(p=p, omega_bar_B=omega)
    w_P = ca.sqrt(lin["f_bar"] / p[PARAMETERS.index("kappa_f")])
    # the hover unknowns: Omega = r_B + w_P (the propeller relative to the body) and omega
    unknowns = HOVER_BLOCKS.vertcat({"Omega": omega[2] + w_P, "omega": omega})
    residual = hover_residual(drag_law)(unknowns, p)
    A_data = ca.reshape(data["A_S"], 3, 3).T
    sigma = data["sigma"]
    cost = ca.sumsqr((omega - data["omega"]) / sigma) + ca.sumsqr((lin["A_S"] - A_data) / sigma)
    decision, parameters = ca.vertcat(theta, omega), ca.vertcat(p0, data_vector)
    nlp = {"x": decision, "p": parameters, "f": cost, "g": residual}
    solver = ca.nlpsol(
        "monospinner_fit",
        "ipopt",
        nlp,
        {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-12},
    )
    evaluate = ca.Function("fit_evaluate", [theta, omega, p0], [p, lin["A_S"]])
    return solver, evaluate


def fit_parameters(
    p_known: np.ndarray,
    data: FitData,
    drag_law: str = "norm",
    n_starts: int = 12,
    seed: int = 0,
) -> FitResult:
    """Fit the parameters of :data:`FITTED` to the thesis's hover rates and A_S^C block.

    Parameters
    ----------
    p_known
        Full parameter vector. The entries named in :data:`FITTED` are replaced by the fit;
        the others (m, I_B, r_P,z, kappa_f, g, tau_mot) are kept.
    data
        The values to match.
    drag_law
        Drag law of the model.
    n_starts
        Number of random starting points (uniform within the bounds, seeded).
    seed
        Seed of the starting points.

    Returns
    -------
    FitResult
        The best of the local optima found; ``costs`` lists all of them.

    Examples
    --------
    Data generated by the reference Monospinner's own model are fitted exactly, and the fit
    recovers its parameters; ``costs`` shows a start that ended in a local minimum:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import linearization
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> from omnispin.solvers.hover import solve_hover
    >>> vehicle = MonospinnerParams.reference()
    >>> p = vehicle.vector()
    >>> omega = solve_hover(p, vehicle.drag_law).omega_body
    >>> A_S = np.asarray(linearization(vehicle.drag_law)(p=p, omega_bar_B=omega)["A_S"])
    >>> fit = fit_parameters(p, FitData(omega, A_S), vehicle.drag_law, n_starts=3)
    >>> fit.cost < 1e-4, bool(np.allclose(fit.p, p, rtol=1e-4, atol=0.0))
    (True, True)
    >>> [cost < 1e-4 for cost in fit.costs]  # the optimum of each start, sorted
    [True, True, False]
    >>> round(fit.fitted["kappa"], 4)  # "of the order of 1.5 cm"
    0.0155
    """
    solver, evaluate = _fit_nlp(drag_law)
    lbx = [lo / s for _, s, lo, _ in FITTED] + [-100.0, -100.0, 0.0]
    ubx = [hi / s for _, s, _, hi in FITTED] + [100.0, 100.0, 100.0]
    par = np.concatenate(
        [p_known, _DATA.pack(omega=data.omega_body, A_S=data.A_S.ravel(), sigma=data.sigma)]
    )
    rng = np.random.default_rng(seed)
    best = None
    costs = []
    for _ in range(n_starts):
        theta0 = [rng.uniform(lo / s, 0.5 * hi / s) for _, s, lo, hi in FITTED]
        sol = solver(x0=np.r_[theta0, data.omega_body], lbx=lbx, ubx=ubx, lbg=0, ubg=0, p=par)
        status = solver.stats()["return_status"]
        cost = float(sol["f"])
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            continue
        costs.append(cost)
        if best is None or cost < best[0]:
            best = (cost, np.array(sol["x"]).ravel(), status)
    if best is None:
        raise RuntimeError("the identification NLP did not converge from any start")
    cost, x, status = best
    p, A_S = (np.array(a) for a in evaluate(x[: len(FITTED)], x[len(FITTED) :], p_known))
    p = p.ravel()
    return FitResult(
        p=p,
        fitted={name: float(p[PARAMETERS.index(name)]) for name, *_ in FITTED},
        omega_body=x[len(FITTED) :],
        A_S=A_S,
        cost=cost,
        status=status,
        costs=tuple(sorted(costs)),
    )
