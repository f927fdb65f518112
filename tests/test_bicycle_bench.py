"""mbptt_mjx.bench_bicycle: the rows scripts/bench.py prints."""

from mbptt_mjx.bench_bicycle import bench_rows


def test_bench_rows_shape_and_consistency():
    (row,) = bench_rows("cpu", batch=2, steps=10, repeats=1)
    assert {"body", "batch", "device", "steps_per_s_forward", "steps_per_s_grad", "grad_over_forward"} <= set(row)
    assert row["body"] == "bicycle-analytic" and row["batch"] == 2 and row["device"] == "cpu"
    assert row["steps_per_s_forward"] > 0 and row["steps_per_s_grad"] > 0
    ratio = row["steps_per_s_forward"] / row["steps_per_s_grad"]
    assert abs(ratio - row["grad_over_forward"]) < 1e-9 * ratio
