"""``docs/workflow.md`` runs as written, and its numbers are what its commands produce."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from omnispin.toolbox.omav import tracking_errors
from omnispin.toolbox.omav.simulation import SimulationLog

PAGE = Path(__file__).resolve().parents[1] / "docs" / "workflow.md"


def _blocks() -> list[tuple[str, str]]:
    """The page's ``sh`` and ``python`` blocks, in order."""
    return re.findall(r"```(sh|python)\n(.*?)```", PAGE.read_text(), flags=re.DOTALL)


@pytest.mark.slow
def test_the_workflow_page_runs_and_its_numbers_are_measured(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    printed = []
    for kind, text in _blocks():
        if kind == "python":
            exec(compile(text, str(PAGE), "exec"), {})
            continue
        for line in text.strip().splitlines():
            argv = shlex.split(line)
            assert argv[0] == "omnispin", line
            proc = subprocess.run([sys.executable, "-m", "omnispin.toolbox.cli.main", *argv[1:]],
                                  capture_output=True, text=True)  # fmt: skip
            assert proc.returncode == 0, (line, proc.stderr)
            printed.append(proc.stdout)
    page = PAGE.read_text().replace("\n", " ")
    reduction = re.search(r"\(([0-9.]+) % of the variance near the task removed\)",
                          "".join(printed)).group(1)  # fmt: skip
    assert f"data remove {reduction} % of `model1`'s posterior variance" in page
    for flight, words in (("flight1", "the first flight's attitude RMS on the default plant is"),
                          ("flight2", "the informative trajectory's RMS is"),
                          ("flight3", "the task flown with `model2` (both flights)"),
                          ("flight4", "with `model1` alone")):
        rms = tracking_errors(SimulationLog.read_csv(f"{flight}/omav_fly_log.csv"))
        quoted = "(" + ", ".join(f"{v:.2f}" for v in rms["attitude_rms_deg"]) + ")"
        assert f"{words} {quoted}" in page, (flight, quoted)
    first, last = (tracking_errors(SimulationLog.read_csv(f"{f}/omav_fly_log.csv"))
                   for f in ("flight1", "flight3"))  # fmt: skip
    assert np.max(last["attitude_rms_deg"]) < 0.1 * np.min(first["attitude_rms_deg"])
    assert (tmp_path / "next.csv").exists() and (tmp_path / "flight-code").is_dir()
