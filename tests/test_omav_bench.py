import math

from omnispin.toolbox.bench.omav import bench_allocation


def test_bench_allocation_reports_medians_and_matching_c_code():
    result = bench_allocation(quick=True)
    for key in ("pinv_python_s", "pinv_c_s", "pinv_c_native_s", "qp_python_s"):
        assert math.isfinite(result[key]) and result[key] > 0.0
    assert result["max_pinv_c_difference"] < 1e-9
