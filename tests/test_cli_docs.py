"""``docs/cli.md`` documents every command of the parser, its options, every study and benchmark."""

import argparse
import re
from pathlib import Path

import pytest
from omnispin.studies import STUDIES
from omnispin.toolbox.bench import BENCHMARKS
from omnispin.toolbox.cli.main import build_parser

CLI_DOC = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()


def _commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()) -> list[tuple]:
    """``(path, parser)`` of every command of ``parser`` that takes no further subcommand."""
    groups = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not groups:
        return [(path, parser)]
    return [leaf for group in groups for name, sub in group.choices.items()
            for leaf in _commands(sub, (*path, name))]  # fmt: skip


def _section(title: str) -> str:
    """The text of the ``## `title``` section of the page, up to the next ``## ``."""
    start = CLI_DOC.index(f"## `{title}`")
    end = CLI_DOC.find("\n## ", start + 1)
    return CLI_DOC[start : end if end > 0 else None]


def test_the_synopsis_lists_every_command():
    synopsis = CLI_DOC.split("```")[1]
    commands = [" ".join(path) for path, _ in _commands(build_parser())]
    assert len(commands) >= 10
    missing = [c for c in commands if f"omnispin {c}" not in synopsis]
    assert not missing, f"not in the synopsis of docs/cli.md: {missing}"


def test_every_option_is_documented():
    missing = [
        f"{' '.join(path)} {option}"
        for path, parser in _commands(build_parser())
        for action in parser._actions
        for option in action.option_strings
        if option.startswith("--") and option != "--help"
        and not any(f"{left}{option}{right}" in CLI_DOC
                    for left in "`[ " for right in "` ]")  # fmt: skip
    ]
    assert not missing, f"options not in docs/cli.md: {missing}"


@pytest.mark.parametrize(("section", "names"), [("omnispin study NAME", STUDIES),
                                                ("omnispin bench NAME", BENCHMARKS)])
def test_every_study_and_benchmark_has_its_heading(section, names):
    headings = set(re.findall(r"^### `([^`]+)`", _section(section), flags=re.MULTILINE))
    missing = sorted(set(names) - headings)
    assert not missing, f"no heading in '{section}' of docs/cli.md: {missing}"


def test_a_code_generator_fails_when_any_of_its_checks_does_not_match():
    from omnispin.toolbox.cli.main import codegen_checks_pass

    good = {"match": True}
    assert codegen_checks_pass({"check": good, "estimator": None, "run": {}})
    assert codegen_checks_pass({"check": good, "estimator": {"check": good},
                                "run": {"host_comparison": good}})  # fmt: skip
    for bad in ({"check": {"match": False}}, {"estimator": {"check": {"match": False}}},
                {"run": {"host_comparison": {"match": False}}}):  # fmt: skip
        assert not codegen_checks_pass({"check": good, **bad})


def test_study_and_bench_json_has_no_non_finite_numbers():
    import json
    import math

    from omnispin.toolbox.cli.main import strict_json

    summary = {"a": math.inf, "b": [1.0, math.nan, {"c": -math.inf, "d": 2}], "e": "x",
               "f": None, "g": (3.5,)}  # fmt: skip
    text = json.dumps(strict_json(summary), allow_nan=False)
    assert json.loads(text) == {"a": None, "b": [1.0, None, {"c": None, "d": 2}], "e": "x",
                                "f": None, "g": [3.5]}  # fmt: skip


def test_a_cortex_m7_run_matches_the_host_only_bit_for_bit():
    import numpy as np
    from omnispin.toolbox.cli.main import example_run

    def runs(cortex_output):
        outputs = {"host": np.array([[1.0, 2.0], [3.0, 4.0]]), "cortex-m7": cortex_output}

        def run_example(program, target):
            return {"command": str(program), "returncode": 0, "done": True,
                    "stack_used_bytes": None if target == "host" else 100,
                    "status": np.zeros(2, dtype=int), "gains": outputs[target]}  # fmt: skip

        return example_run(lambda out, target: target, run_example, "out", "cortex-m7",
                           ("gains",))  # fmt: skip

    same = runs(np.array([[1.0, 2.0], [3.0, 4.0]]))
    assert same["host_comparison"] == {"steps": 2, "max_difference": 0.0, "same_status": True,
                                       "match": True}  # fmt: skip
    assert same["stack_used_bytes"] == 100 and "state_bytes" not in same
    off = runs(np.array([[1.0, 2.0], [3.0, 4.0 + 2**-50]]))["host_comparison"]
    assert not off["match"] and off["max_difference"] == 2**-50
    assert runs(np.ones((1, 2)))["host_comparison"]["max_difference"] is None
