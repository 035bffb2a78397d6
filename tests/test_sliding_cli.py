"""``omnispin omav sliding-train``: the Part C pipeline from the command line."""

import json
import subprocess
import sys

import numpy as np
import pytest
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.sliding.controllers import StudentPolicy
from omnispin.toolbox.sliding.learning import initial_weights

SIZES = (6, 32, 32, 32, 2)


def _written_run(folder, kind, seed=3):
    """The files a finished run leaves (a policy of random weights, a training record)."""
    rng = np.random.default_rng(seed)
    policy = StudentPolicy(initial_weights(SIZES, rng), np.zeros(6), np.ones(6))
    policy.save(folder / f"policy_{kind}.json")
    search = {"schedule": {"t_contact": 0.2}, "seconds": 1.0, "evaluations": 8,
              "initial_reward": -2.0, "final_reward": -1.0, "rewards": [-1.5, -1.0]}
    record = {"seconds": 2.0, "rollout_seconds": 1.0, "fit_seconds": 1.0, "losses": [0.01],
              "samples": [100], "teacher_reward": -9.0, "student_reward": [-9.5],
              "teacher_search": search}  # fmt: skip
    (folder / f"training_{kind}.json").write_text(json.dumps(record))
    (folder / f"teacher_{kind}.json").write_text(json.dumps(search))
    return policy, record


def test_resume_reads_a_finished_run_and_refuses_other_settings(tmp_path, capsys):
    policy, record = _written_run(tmp_path, "rock")
    argv = ["omav", "sliding-train", "--kind", "rock", "--quick", "--resume", "--json",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reused"] and out["kind"] == "rock" and out["quick"] and out["seed"] == 0
    assert out["student"]["student_reward"] == record["student_reward"]
    assert out["teacher"]["evaluations"] == 8
    assert json.loads((tmp_path / "run_rock.json").read_text())["kind"] == "rock"
    np.testing.assert_array_equal(StudentPolicy.load(out["files"]["policy"]).theta,
                                  policy.theta)  # fmt: skip
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", *argv[:-2], "--seed", "1",
         "--out", str(tmp_path)], capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "resume: the settings differ" in lines[0]


@pytest.mark.slow
def test_quick_training_gives_a_policy_the_code_generator_takes(tmp_path, capsys):
    """The quick pipeline (about 100 s): the student imitates its teacher's reward (7.12)."""
    assert main(["omav", "sliding-train", "--kind", "flat", "--quick", "--no-progress",
                 "--json", "--out", str(tmp_path)]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert not out["reused"] and out["student"]["samples"][-1] > out["student"]["samples"][0]
    teacher, student = out["student"]["teacher_reward"], out["student"]["student_reward"][-1]
    assert abs(student - teacher) < 0.1 * abs(teacher)
    assert out["teacher"]["final_reward"] > out["teacher"]["initial_reward"]
    assert main(["omav", "sliding-codegen", "--policy", out["files"]["policy"],
                 "--duration", "3", "--json", "--out", str(tmp_path / "c")]) == 0
    assert json.loads(capsys.readouterr().out)["check"]["match"]
