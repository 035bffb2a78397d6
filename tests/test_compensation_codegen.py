"""`omnispin omav compensation-codegen`: the C builds, equals Python, fits, survives fuzzing."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from omnispin.solvers.codegen import CompileError, compile_c
from omnispin.solvers.compensation import CompensatorSettings, compensation_step
from omnispin.solvers.compensation_codegen import (
    build,
    example_sequence,
    fuzz,
    parse_example_output,
    run_example,
    write_sources,
)
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.learning import subsample_kmedoids

needs_arm = pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                               reason="arm-none-eabi-gcc not installed")
needs_qemu = pytest.mark.skipif(shutil.which("qemu-system-arm") is None,
                                reason="qemu-system-arm not installed")


@pytest.fixture(scope="module")
def model_file(mismatch_model, tmp_path_factory):
    return mismatch_model.save(tmp_path_factory.mktemp("gp") / "model.npz")


def _python_sequence(model, settings, sequence):
    prev = np.zeros(6)
    out = []
    for w in sequence:
        step = compensation_step(model, settings, w, prev)
        prev = step.delta_w
        out.append(step)
    return out


def test_cli_host_build_runs_and_equals_python(model_file, mismatch_model, tmp_path, capsys):
    out_dir = tmp_path / "c"
    assert main(["omav", "compensation-codegen", "--model", str(model_file), "--out", str(out_dir),
                 "--run", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_points"] == 60 and out["n_gps"] == 3
    assert out["run"]["returncode"] == 0 and out["run"]["done"]
    assert out["build"]["stack_bytes"] > 0 and out["build"]["flash_bytes"] > 0
    for name in ("omnispin_gp.h", "omnispin_gp.c", "omnispin_gp_model.h", "omnispin_gp_config.h",
                 "omnispin_gp_example.c", "Makefile"):
        assert (out_dir / name).exists()
    source = (out_dir / "omnispin_gp.c").read_text() + (out_dir / "omnispin_gp.h").read_text()
    assert "malloc" not in source and "casadi" not in source
    # the example's printed bit patterns equal the Python solver's results
    result = run_example(build(out_dir, "host"))
    commands = example_sequence(mismatch_model)
    steps = _python_sequence(mismatch_model, CompensatorSettings(), commands)
    np.testing.assert_allclose(result["delta_w"], [s.delta_w for s in steps], rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["sigma"], [s.sigma for s in steps], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(result["status"], [s.status_code for s in steps])
    np.testing.assert_array_equal(result["iterations"], [s.iterations for s in steps])


@pytest.mark.parametrize("command", [["omav", "compensation-codegen"], ["codegen", "compensation"]])
def test_cli_rejects_a_corrupt_model(tmp_path, capsys, command):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a model")
    assert main([*command, "--model", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "bad.npz" in err and "Traceback" not in err
    assert main([*command, "--model", str(bad), "--out", str(tmp_path), "--filter-gain", "2"]) == 2


@needs_arm
@pytest.mark.parametrize(
    "options, message",
    [
        (["--filter-gain", "2"], "--filter-gain: must be finite, >= 0 and < 1"),
        (["--local-points", "0"], "--local-points: must be an integer in 1..1000"),
        (["--max-iterations", "-1"], "--max-iterations: must be an integer in 0..100"),
        (["--sequence", "{tmp}/short.csv"], "--sequence: must have shape (K, 6)"),
        (["--fuzz", "5", "--seed", "-1"], "argument --seed: must be a non-negative integer"),
    ],
)
def test_cli_names_the_bad_option(model_file, tmp_path, options, message):
    (tmp_path / "short.csv").write_text("1.0,2.0\n")
    options = [o.format(tmp=tmp_path) for o in options]
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", "omav", "compensation-codegen",
         "--model", str(model_file), "--out", str(tmp_path / "c"), *options],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert message in proc.stderr.strip().splitlines()[-1]


def test_cortex_m7_build_fits_flash_and_ram(mismatch_data, mismatch_model, tmp_path):
    commands, targets = mismatch_data
    idx = subsample_kmedoids(commands, 100)  # N = 100 and three GPs (sizes need no new fit)
    model = GPModel.from_data(
        commands[idx], targets[idx][:, 3:], output_index=[3, 4, 5],
        lengthscale=mismatch_model.lengthscale, signal_variance=mismatch_model.signal_variance,
        noise_variance=mismatch_model.noise_variance, mean=mismatch_model.mean,
    )
    write_sources(model, tmp_path, target="cortex-m7")
    assert "omnispin_gp_cholesky" not in (tmp_path / "omnispin_gp_model.h").read_text()
    report = build(tmp_path, "cortex-m7")
    assert report.fits_budget, report.as_dict()
    assert report.flash_bytes <= 64 * 1024 and report.ram_bytes <= 16 * 1024
    assert set(report.stack_external) <= {"exp", "sqrt", "memset", "memcpy"}


@needs_arm
@needs_qemu
@pytest.mark.slow
def test_qemu_cortex_m7_reproduces_the_host(model_file, tmp_path, capsys):
    assert main(["omav", "compensation-codegen", "--model", str(model_file), "--out", str(tmp_path),
                 "--target", "cortex-m7", "--run", "--json"]) == 0
    run = json.loads(capsys.readouterr().out)["run"]
    assert run["returncode"] == 0 and run["steps"] == 200
    assert run["host_comparison"]["match"]
    assert run["host_comparison"]["max_difference"] <= 1e-12
    assert run["stack_used_bytes"] < 16 * 1024


def test_fuzz_small(mismatch_model):
    result = fuzz(mismatch_model, 10_000, seed=3)
    assert result["returncode"] == 0 and result["sanitizer"] == "", result
    assert result["cases"] == 10_000 and result["violations"] == 0
    assert result["max_iterations"] <= 20  # the largest cap the fuzzer draws
    assert result["nonfinite_input"] > 0 and result["out_of_range"] > 0


def test_fuzz_builds_and_passes_for_a_one_point_model(mismatch_model):
    """N = 1: the local variance's candidate arrays hold one point (GCC warned of them)."""
    X = np.asarray(mismatch_model.X)[:1]
    one = GPModel.from_data(
        X, np.zeros((1, mismatch_model.n_outputs)), output_index=mismatch_model.output_index,
        lengthscale=mismatch_model.lengthscale, signal_variance=mismatch_model.signal_variance,
        noise_variance=mismatch_model.noise_variance, mean=mismatch_model.mean,
    )  # fmt: skip
    result = fuzz(one, 1000, seed=2)
    assert result["returncode"] == 0 and result["sanitizer"] == "", result
    assert result["violations"] == 0


@pytest.mark.slow
def test_fuzz_one_million(mismatch_model):
    result = fuzz(mismatch_model, 1_000_000, seed=1)
    assert result["returncode"] == 0 and result["violations"] == 0, result


def test_parse_example_output_is_exact():
    text = "s 00000000 00000001" + " 3ff0000000000000" * 6 + " 0000000000000000" * 2
    text += "\ns ffffffff 00000000" + " 8000000000000000" * 8 + "\ndone\n"
    out = parse_example_output(text)
    assert out["status"].tolist() == [0, -1] and out["iterations"].tolist() == [1, 0]
    assert out["delta_w"][0].tolist() == [1.0] * 6 and out["done"]


def test_run_example_program_names_the_columns(tmp_path):
    from omnispin.solvers.codegen import run_example_program

    def program(name, text):
        path = tmp_path / name
        path.write_text(f"#!/bin/sh\nprintf '{text}'\n")
        path.chmod(0o755)
        return path

    lines = ("sizes 00000028 000002d8\\n"
             "s 00000000 3ff0000000000000 4000000000000000 c008000000000000\\n"
             "s fffffffc 0000000000000000 8000000000000000 3fe0000000000000\\ndone\\n")
    out = run_example_program(program("ok", lines), "host", 10.0, [("u", 1), ("w", 2)])
    assert out["status"].tolist() == [0, -4] and out["u"].tolist() == [1.0, 0.0]
    assert out["w"].tolist() == [[2.0, -3.0], [-0.0, 0.5]]
    assert (out["state_bytes"], out["workspace_bytes"], out["done"]) == (40, 728, True)
    silent = run_example_program(program("silent", ""), "host", 10.0, [("w", 6)])
    assert silent["w"].shape == (0, 6) and silent["state_bytes"] is None and not silent["done"]
    no_sizes = run_example_program(program("none", lines), "host", 10.0, [("u", 3)], sizes=False)
    assert "state_bytes" not in no_sizes and no_sizes["u"].shape == (2, 3)


def test_compile_c_caches_by_content(tmp_path):
    source = tmp_path / "prog.c"
    source.write_text('#include "value.h"\nint main(void) { return VALUE; }\n')
    (tmp_path / "value.h").write_text("#define VALUE 4\n")
    first = compile_c([source], kind="executable", cache_dir=tmp_path / "cache")
    assert compile_c([source], kind="executable", cache_dir=tmp_path / "cache") == first
    (tmp_path / "value.h").write_text("#define VALUE 5\n")
    assert compile_c([source], kind="executable", cache_dir=tmp_path / "cache") != first
    renamed = compile_c([source], kind="executable", name="other", cache_dir=tmp_path / "cache")
    assert renamed.name == "other" and renamed.exists()  # the same sources under another name
    source.write_text("int main(void) { return undefined; }\n")
    with pytest.raises(CompileError):
        compile_c([source], kind="executable", flags=("-Werror",), cache_dir=tmp_path / "cache")
