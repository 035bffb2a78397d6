"""``omnispin omav sliding-train``: a sliding policy by the student-teacher pipeline of Part C.

The teacher search by CMA-ES on the reward (7.12), then the student by (7.13) with DAgger
(:func:`omnispin.toolbox.sliding.learning.train_policy`, the settings of
``omnispin study omav-sliding``), on the training surfaces of one kind. Writes
``policy_KIND.json`` (for ``omnispin omav sliding-codegen`` and
:meth:`~omnispin.toolbox.sliding.controllers.StudentPolicy.load`), ``teacher_KIND.json`` and
``training_KIND.json`` as each finishes, and the run's settings in ``run_KIND.json``;
``--resume`` reads the finished ones (and refuses if the settings differ).

JSON keys (``--json``) are documented in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from omnispin.toolbox.cli.main import json_text, output_directory, seed_argument
from omnispin.toolbox.sliding.learning import KINDS, train_policy
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.study_runner import check_resume

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sliding-train`` command to the ``omav`` group's subparsers."""
    p = subparsers.add_parser(
        "sliding-train",
        help="train a gain policy for aerial sliding (teacher search, then student and DAgger)",
        description="Search the privileged teacher's gain schedule by CMA-ES on the reward "
        "(7.12), then fit the student network (7.13) with DAgger rounds, on randomised "
        "training surfaces of one kind (thesis Part C section 3.5).",
    )
    p.add_argument("--kind", choices=KINDS, required=True,
                   help="training surfaces: flat patches, 1-2 cm steps or rock")
    p.add_argument("--params", type=Path,
                   help="sliding parameter file (TOML; default: the shipped omav_sliding.toml)")
    p.add_argument("--quick", action="store_true",
                   help="the quick mode's smaller search and training (as the study's --quick)")
    p.add_argument("--seed", type=seed_argument, default=0,
                   help="seed of the scenarios, the noise and the initial weights "
                        "(default: %(default)s)")  # fmt: skip
    p.add_argument("--resume", action="store_true",
                   help="read the teacher and the student if already written in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--out", type=output_directory, default=Path("omnispin-out/omav-sliding-train"),
        help="output directory (default: %(default)s)",
    )
    p.add_argument("--json", action="store_true", help="print the JSON summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train (or read back) the policy of one kind; print its record."""
    params = (SlidingParams.reference() if args.params is None
              else SlidingParams.from_toml(args.params))  # fmt: skip
    settings = {"kind": args.kind, "quick": args.quick, "seed": args.seed,
                "params": params.to_dict()}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    check_resume(args.out, settings, args.resume, name=f"run_{args.kind}.json")
    _, record, reused = train_policy(params, args.out, args.kind, quick=args.quick,
                                     resume=args.resume, seed=args.seed,
                                     progress=not args.no_progress)  # fmt: skip
    search = record["teacher_search"]
    summary: dict[str, Any] = {
        "kind": args.kind,
        "params": "reference" if args.params is None else str(args.params),
        "quick": args.quick,
        "seed": args.seed,
        "reused": reused,
        "files": {name: str(args.out / f"{name}_{args.kind}.json")
                  for name in ("policy", "teacher", "training")},
        "teacher": {key: search[key] for key in ("schedule", "initial_reward", "final_reward",
                                                 "evaluations", "seconds")},
        "student": {key: record[key] for key in ("seconds", "losses", "samples",
                                                 "teacher_reward", "student_reward")},
    }  # fmt: skip
    if args.json:
        print(json_text(summary, 2))
    else:
        student = summary["student"]
        print(f"{'read' if reused else 'trained'} the {args.kind} policy: "
              f"{summary['files']['policy']}")
        print(f"teacher reward {student['teacher_reward']:.3f}, student "
              f"{student['student_reward'][-1]:.3f} per step (7.12); training "
              f"{summary['teacher']['seconds'] + student['seconds']:.0f} s")  # fmt: skip
    return 0
