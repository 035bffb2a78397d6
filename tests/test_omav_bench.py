import math

from omnispin.toolbox.bench.omav import bench_allocation


def test_bench_allocation_reports_medians_and_matching_c_code():
    result = bench_allocation(quick=True)
    for key in ("pinv_python_s", "pinv_c_s", "pinv_c_native_s", "qp_python_s"):
        assert math.isfinite(result[key]) and result[key] > 0.0
    assert result["max_pinv_c_difference"] < 1e-9


def test_bench_observer_times_the_c_against_the_casadi_block():
    from omnispin.toolbox.bench.observer import bench_observer

    result = bench_observer(quick=True)
    assert result["calls"] == 750 and result["gp_points"] == 60
    for case in ("no_model", "gp_exact", "gp_local"):
        row = result[case]
        assert 0.0 < row["c_median_us"] <= row["c_max_us"]
        assert row["ratio"] == row["casadi_median_us"] / row["c_median_us"]
        assert row["c_status_ok"] == result["calls"] and row["max_difference"] <= 1e-9
