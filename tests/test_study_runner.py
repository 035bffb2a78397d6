import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from omnispin.toolbox import study_runner
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.study_runner import Task, read_results, run_tasks, task_seed


def draw(payload, seed):
    """Module-level task: random numbers from the task's seed."""
    rng = np.random.default_rng(seed)
    return {"n": payload, "values": rng.standard_normal(payload).tolist()}


def slow_draw(payload, seed):
    time.sleep(0.2)
    return draw(payload, seed)


TASKS = [Task(f"t{i}", 3 + i % 4) for i in range(12)]


def marked_sleep(payload, seed):
    """Module-level task: sleep, then leave a file named after the task."""
    folder, name = payload
    time.sleep(0.5)
    (Path(folder) / name).write_text("")
    return name


def test_a_stopped_pool_does_not_run_the_tasks_not_started(tmp_path):
    """Ctrl-C (or any stop of the consumer) drops the queued tasks instead of running them."""
    tasks = [Task(f"t{i}", (str(tmp_path), f"t{i}")) for i in range(20)]
    completed = study_runner._completed_local(marked_sleep, tasks, 0, 2)
    next(completed)
    completed.close()  # what an exception in the consumer's loop does
    assert len(list(tmp_path.iterdir())) < 10  # 20 without the cancel, 10 s of work


def test_task_seed_depends_on_seed_and_id_only():
    a = task_seed(7, "x").generate_state(4)
    assert np.array_equal(a, task_seed(7, "x").generate_state(4))
    assert not np.array_equal(a, task_seed(8, "x").generate_state(4))
    assert not np.array_equal(a, task_seed(7, "y").generate_state(4))


def test_results_independent_of_worker_count(tmp_path):
    serial = run_tasks(draw, TASKS, tmp_path / "a.jsonl", seed=3, workers=1, progress=False)
    pooled = run_tasks(draw, TASKS, tmp_path / "b.jsonl", seed=3, workers=2, progress=False)
    assert serial == pooled
    assert list(serial) == [t.id for t in TASKS]
    assert read_results(tmp_path / "b.jsonl") == pooled


def test_resume_skips_finished_and_drops_truncated_line(tmp_path):
    path = tmp_path / "r.jsonl"
    full = run_tasks(draw, TASKS, tmp_path / "full.jsonl", seed=1, workers=1, progress=False)
    # an interrupted run: five tasks written, the sixth cut short
    lines = [json.dumps({"id": t.id, "result": full[t.id]}) for t in TASKS[:6]]
    path.write_text("\n".join(lines[:5]) + "\n" + lines[5][:17])
    calls = []

    def counting(payload, seed):
        calls.append(payload)
        return draw(payload, seed)

    resumed = run_tasks(counting, TASKS, path, seed=1, workers=1, resume=True, progress=False)
    assert resumed == full
    assert len(calls) == len(TASKS) - 5
    assert read_results(path) == full


def test_kill_minus_9_then_resume_gives_identical_results(tmp_path):
    path = tmp_path / "k.jsonl"
    reference = run_tasks(slow_draw, TASKS, tmp_path / "ref.jsonl", seed=5, workers=1,
                          progress=False)  # fmt: skip
    script = (
        "from pathlib import Path\n"
        "from test_study_runner import TASKS, slow_draw\n"
        "from omnispin.toolbox.study_runner import run_tasks\n"
        f"run_tasks(slow_draw, TASKS, Path({str(path)!r}), seed=5, workers=1, progress=False)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parent)}
    proc = subprocess.Popen([sys.executable, "-c", script], env=env)
    deadline = time.time() + 60
    while time.time() < deadline and len(read_results(path)) < 3:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = read_results(path)
    assert 3 <= len(partial) < len(TASKS)
    resumed = run_tasks(slow_draw, TASKS, path, seed=5, workers=2, resume=True, progress=False)
    assert resumed == reference


def test_duplicate_ids_rejected(tmp_path):
    with pytest.raises(ValueError):
        run_tasks(draw, [Task("a", 1), Task("a", 2)], tmp_path / "d.jsonl", progress=False)


def test_unreachable_scheduler_is_a_parameter_error(tmp_path, monkeypatch):
    monkeypatch.setattr(study_runner, "SCHEDULER_TIMEOUT_S", 1)
    with pytest.raises(ParameterError) as err:
        run_tasks(draw, TASKS[:2], tmp_path / "d.jsonl", scheduler="tcp://127.0.0.1:1",
                  progress=False)
    assert err.value.field == "--scheduler"


def test_design_study_tasks_on_local_cluster_equal_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    from omnispin.studies.monospinner_design import monte_carlo_task
    from omnispin.toolbox.monospinner.design import DesignSettings, saturation_task

    settings = DesignSettings()
    ys = [-0.1, -0.05, 0.0]
    sat = [Task(f"s{x}", {"x": x, "ys": ys, "settings": settings}) for x in (-0.4, -0.23)]
    mc = [
        Task(f"m{x}", {"x": x, "y": -0.03, "settings": settings, "vehicles": 4,
                       "perturbation": 0.05, "duration_s": 0.5, "failure_distance_m": 0.01})
        for x in (-0.36, -0.32)
    ]  # fmt: skip
    local_sat = run_tasks(saturation_task, sat, tmp_path / "ls.jsonl", workers=2, progress=False)
    local_mc = run_tasks(monte_carlo_task, mc, tmp_path / "lm.jsonl", seed=4, workers=1,
                         progress=False)  # fmt: skip
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:  # fmt: skip
        address = cluster.scheduler_address
        remote_sat = run_tasks(saturation_task, sat, tmp_path / "rs.jsonl", scheduler=address,
                               progress=False)  # fmt: skip
        remote_mc = run_tasks(monte_carlo_task, mc, tmp_path / "rm.jsonl", seed=4,
                              scheduler=address, progress=False)  # fmt: skip
    assert remote_sat == local_sat
    assert remote_mc == local_mc
    assert all(r["status"] == "ok" and r["median_final_distance"] > 0 for r in local_mc.values())


def test_cached_section_reads_back_only_with_resume(tmp_path):
    from omnispin.toolbox.study_runner import cached_section

    calls = []

    def compute():
        calls.append(1)
        return {"value": len(calls)}

    path = tmp_path / "section.json"
    assert cached_section(path, False, compute) == {"value": 1}
    assert cached_section(path, True, compute) == {"value": 1}  # read back, not computed
    assert len(calls) == 1
    assert cached_section(path, False, compute) == {"value": 2}  # without resume: computed
    assert json.loads(path.read_text()) == {"value": 2}


def test_check_resume_refuses_a_run_made_with_other_settings(tmp_path):
    from omnispin.toolbox.params import ParameterError
    from omnispin.toolbox.study_runner import check_resume

    check_resume(tmp_path, {"quick": True, "seed": 0}, resume=False)
    check_resume(tmp_path, {"quick": True, "seed": 0}, resume=True)  # same settings: fine
    with pytest.raises(ParameterError, match="resume"):
        check_resume(tmp_path, {"quick": False, "seed": 0}, resume=True)
    check_resume(tmp_path, {"quick": False, "seed": 0}, resume=False)  # a new run overwrites
    assert json.loads((tmp_path / "run.json").read_text()) == {"quick": False, "seed": 0}


@pytest.mark.parametrize("study", ["mpc", "omav-compensation", "omav-sliding"])
def test_section_studies_refuse_to_resume_a_run_of_other_settings(study, tmp_path, capsys):
    """A --resume that would mix sections of a --quick run into a full one stops at once."""
    from omnispin.toolbox.cli.main import main

    out = tmp_path / study
    out.mkdir()
    (out / "run.json").write_text(json.dumps({"quick": True, "seed": 0}))
    for section in ("monospinner_roa.json", "table_5_1.json", "section_step.json"):
        (out / section).write_text("{}")  # a section the full run must not read back
    assert main(["study", study, "--resume", "--no-progress", "--out", str(tmp_path)]) == 2
    assert "resume" in capsys.readouterr().err


def test_cached_section_recomputes_a_result_without_its_newest_key(tmp_path):
    from omnispin.toolbox.study_runner import cached_section

    path = tmp_path / "section.json"
    path.write_text(json.dumps({"value": 0}))  # written by an older version of the section
    assert cached_section(path, True, lambda: {"value": 1, "spread": 2}, "spread") == {
        "value": 1, "spread": 2}
    assert cached_section(path, True, lambda: {"value": 3, "spread": 4}, "spread") == {
        "value": 1, "spread": 2}  # now it has the key: read back
