"""The three special cases of the Monospinner's controllability (Part A, 3.2 and app. 10).

``omnispin study monospinner-cases`` draws random vehicles of each case, runs the toolbox's
numerical pipeline on each (hover solver, AD linearization, PBH test, U-tests), compares the
hover solution with the case's closed form, and puts the verdicts next to the thesis's claims
and the SymPy determinants. It prints and saves the table (``cases.md``, ``cases.csv``).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
from omnispin.toolbox.monospinner.analysis import analyze
from omnispin.toolbox.monospinner.special_cases import (
    case1_hover,
    case1_symbolic,
    case2_hover,
    case3_hover,
    random_case_vehicle,
    structural_ui_determinant,
)
from tqdm import tqdm

__all__ = [
    "CLAIMS",
    "CLOSED_FORM",
    "TITLE",
    "evaluate_case",
    "report",
    "run",
    "symbolic_results",
    "table",
]

TITLE = "Special cases of the reduced-state controllability (Part A, section 3.2)"

CLAIMS = {
    1: ("planar object, offset thrust", True),
    2: ("cylinder, diag(Phi, Theta, Theta)", False),
    3: ("thrust through the centre of mass", False),
}
CLOSED_FORM = {1: case1_hover, 2: case2_hover, 3: case3_hover}


def evaluate_case(case: int, n: int, seed: int, progress: bool = False) -> dict[str, Any]:
    """Run the pipeline on ``n`` random vehicles of one case and tally the verdicts.

    Examples
    --------
    Three random vehicles of case 1 (a planar object with offset thrust) all hover as the
    closed form says and are stabilizable, as the thesis claims; those of case 3 (thrust
    through the centre of mass) hover but are not:

    >>> planar = evaluate_case(1, 3, seed=0)
    >>> planar["hover_found"], planar["stabilizable"], planar["u_tests_agree"]
    (3, 3, 3)
    >>> planar["hover_max_rel_error_vs_closed_form"] < 1e-10, planar["agrees_with_thesis"]
    (True, True)
    >>> central = evaluate_case(3, 3, seed=0)
    >>> central["thesis_stabilizable"], central["hover_found"], central["stabilizable"]
    (False, 3, 0)
    >>> central["Ui_rank_max"], central["agrees_with_thesis"]
    (3, True)
    """
    rng = np.random.default_rng([seed, case])
    tally = {"hover_found": 0, "stabilizable": 0, "controllable": 0, "u_tests_agree": 0}
    hover_error, ui_ranks = [], []
    for _ in tqdm(range(n), desc=f"case {case}", disable=not progress, leave=False):
        vehicle = random_case_vehicle(case, rng)
        analysis = analyze(vehicle)
        if not analysis.hover.exists or analysis.controllability is None:
            continue
        tally["hover_found"] += 1
        exact = CLOSED_FORM[case](vehicle)
        hover_error.append(
            float(np.linalg.norm(analysis.hover.omega_body - exact.omega_body))
            / float(np.linalg.norm(exact.omega_body))
        )
        ctrl = analysis.controllability
        tally["stabilizable"] += ctrl.reduced.stabilizable
        tally["controllable"] += ctrl.reduced.controllable
        tally["u_tests_agree"] += (
            ctrl.u_tests.stabilizable == ctrl.reduced.stabilizable
            and ctrl.u_tests.controllable == ctrl.reduced.controllable
        )
        ui_ranks.append(ctrl.u_tests.Ui_rank)
    shape, claim = CLAIMS[case]
    return {
        "case": case,
        "shape": shape,
        "thesis_stabilizable": claim,
        "vehicles": n,
        **tally,
        "hover_max_rel_error_vs_closed_form": max(hover_error) if hover_error else None,
        "Ui_rank_min": min(ui_ranks) if ui_ranks else None,
        "Ui_rank_max": max(ui_ranks) if ui_ranks else None,
        "agrees_with_thesis": tally["hover_found"] == n
        and tally["stabilizable"] == (n if claim else 0),
    }


def symbolic_results() -> dict[str, str]:
    """The SymPy determinants of appendix 10 as strings."""
    case1 = case1_symbolic()
    return {
        "case1_det_U0": str(case1["det_U0"]),
        "case1_det_Ui": str(case1["det_Ui"]),
        "case1_det_ctrb": str(case1["det_ctrb"]),
        "case2_det_Ui": str(structural_ui_determinant(2)),
        "case3_det_Ui": str(structural_ui_determinant(3)),
    }


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown table of the per-case results.

    Examples
    --------
    A header, its separator and one row per case:

    >>> text = table([evaluate_case(case, 2, seed=0) for case in (1, 2, 3)])
    >>> lines = text.splitlines()
    >>> len(lines), lines[1].count("|---")
    (5, 10)
    >>> print(lines[2])
    | 1 | planar object, offset thrust | yes | 2 | 2 | 2 | 2 | 2 | 4-4 | ... |
    >>> print(lines[4])
    | 3 | thrust through the centre of mass | no | 2 | 2 | 0 | 0 | 2 | 3-3 | ... |
    """
    header = (
        "| case | shape | thesis: stabilizable | vehicles | hover found | stabilizable "
        "| controllable | U-tests agree with PBH | Ui rank | hover vs closed form |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    body = ""
    for r in rows:
        err = r["hover_max_rel_error_vs_closed_form"]
        body += (
            f"| {r['case']} | {r['shape']} | {'yes' if r['thesis_stabilizable'] else 'no'} "
            f"| {r['vehicles']} | {r['hover_found']} | {r['stabilizable']} "
            f"| {r['controllable']} | {r['u_tests_agree']} "
            f"| {r['Ui_rank_min']}-{r['Ui_rank_max']} "
            f"| {'-' if err is None else f'{err:.1e}'} |\n"
        )
    return header + body


def report(summary: dict[str, Any]) -> str:
    """The table and the symbolic determinants, as printed by ``omnispin study`` and saved."""
    text = table(summary["cases"])
    text += "\nSymbolic determinants (SymPy, appendix 10):\n\n"
    return text + "".join(f"- `{k}` = `{v}`\n" for k, v in summary["symbolic"].items())


def _vanishes_only_for_d_1() -> bool:
    """Whether ``D = 1`` is the only root of case 1's ``det(Ui)`` (appendix 10.1).

    Solved for the expression's own ``D`` (a positive symbol): ``sp.solve(expr, "D")`` would
    make a new symbol without assumptions, absent from the expression, and find no root.
    """
    case1 = case1_symbolic()
    D = case1["symbols"][-1]
    return sp.solve(case1["det_Ui"], D) == [1]


def run(out_dir: Path, quick: bool = False, progress: bool = True, seed: int = 0) -> dict[str, Any]:
    """Evaluate the three cases, write the table and return the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    n = 20 if quick else 300
    rows = [evaluate_case(case, n, seed, progress) for case in (1, 2, 3)]
    symbolic = symbolic_results()
    (out_dir / "cases.md").write_text(report({"cases": rows, "symbolic": symbolic}))
    with (out_dir / "cases.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return {
        "cases": rows,
        "symbolic": symbolic,
        "case1_det_Ui_vanishes_only_for_D_1": _vanishes_only_for_d_1(),
        "seed": seed,
    }
