"""mbptt_mjx.bench: the rows scripts/bench.py writes (one schema for every system and body)."""

import pytest

from mbptt_mjx import bench
from mbptt_mjx.bodies.point_mass_mjx import MJXPointMassBody
from mbptt_mjx.host import cpu_model, cpu_vector_isa

KEYS = {"system", "body", "batch", "steps", "device", "control_steps_per_s_forward", "control_steps_per_s_grad",
        "grad_over_forward", "remat", "microbatch", "forward_microbatch", "unroll", "substeps",
        "physics_steps_per_s_forward", "physics_steps_per_s_grad"}


@pytest.fixture(scope="module")
def script():
    """scripts/bench.py as a module (it is a script, not part of the package)."""
    from script_loader import load_script

    return load_script("bench")


def test_bench_rows_report_both_organism_bodies(monkeypatch):
    import mbptt_mjx.experiments.organism as organism

    # a 2-substep MJX body, so that the physics-steps column is checked as a product
    make_body = organism.make_body
    monkeypatch.setattr(organism, "make_body", lambda name: MJXPointMassBody(substeps=2) if name == "mjx" else make_body(name))
    rows = bench.bench_rows("organism", ["analytic", "mjx"], [8], steps=4, device="cpu", min_time=0.0, max_repeats=2)
    assert [r["body"] for r in rows] == ["analytic", "mjx"]
    for r in rows:
        assert set(r) == KEYS and r["system"] == "organism" and r["steps"] == 4 and r["batch"] == 8
        assert r["control_steps_per_s_forward"] > 0 and r["control_steps_per_s_grad"] > 0
        assert r["grad_over_forward"] == pytest.approx(r["control_steps_per_s_forward"] / r["control_steps_per_s_grad"])
    assert rows[0]["substeps"] is None and rows[0]["physics_steps_per_s_grad"] is None
    mjx_row = rows[1]
    assert mjx_row["substeps"] == 2
    assert mjx_row["physics_steps_per_s_grad"] == pytest.approx(2 * mjx_row["control_steps_per_s_grad"])


def test_bicycle_row_has_the_same_schema_and_consistent_ratio():
    (row,) = bench.bench_rows("bicycle", ["analytic"], [2], steps=10, device="cpu", min_time=0.0, max_repeats=2)
    assert set(row) == KEYS
    assert row["system"] == "bicycle" and row["body"] == "analytic" and row["batch"] == 2 and row["device"] == "cpu"
    assert row["steps"] == 10 and row["substeps"] is None and row["remat"] is False
    remat = bench.throughput("bicycle", "analytic", 2, steps=10, device="cpu", min_time=0.0, max_repeats=2, remat=True)
    assert set(remat) == KEYS and remat["remat"] is True and remat["microbatch"] is None
    parts = bench.throughput("bicycle", "analytic", 2, steps=10, device="cpu", min_time=0.0, max_repeats=2,
                             microbatch=1)
    assert set(parts) == KEYS and parts["microbatch"] == 1 and parts["control_steps_per_s_grad"] > 0
    with pytest.raises(ValueError, match="microbatch 3 must divide the batch of 2 trajectories"):
        bench.throughput("bicycle", "analytic", 2, steps=10, microbatch=3)
    assert row["control_steps_per_s_forward"] > 0 and row["control_steps_per_s_grad"] > 0
    ratio = row["control_steps_per_s_forward"] / row["control_steps_per_s_grad"]
    assert abs(ratio - row["grad_over_forward"]) < 1e-9 * ratio
    with pytest.raises(ValueError, match="unknown system 'boat'"):
        bench.throughput("boat", "analytic", 2)


def test_a_body_limited_per_call_runs_both_passes_in_parts(monkeypatch):
    """Where the backend steps fewer rides of a body per compiled call than the row's batch (an MJX
    bicycle on the CPU, `experiments.bicycle.max_rides`), the row runs both passes over parts of the
    largest divisor of the batch within the limit (here 3 of 6, the limit 4) and says so; a part
    given above the limit is refused by name; no limit, no parts."""
    import mbptt_mjx.experiments.bicycle as B

    monkeypatch.setattr(B, "max_rides", lambda body: 4)
    row = bench.throughput("bicycle", "analytic", 6, steps=5, device="cpu", min_time=0.0, max_repeats=2)
    assert set(row) == KEYS and row["forward_microbatch"] == 3 and row["microbatch"] == 3
    assert row["control_steps_per_s_forward"] > 0 and row["control_steps_per_s_grad"] > 0
    with pytest.raises(ValueError, match="batch 6 in parts of 6 steps 6 rides at once.*at most 4"):
        bench.throughput("bicycle", "analytic", 6, steps=5, microbatch=6)
    monkeypatch.setattr(B, "max_rides", lambda body: None)
    whole = bench.throughput("bicycle", "analytic", 6, steps=5, device="cpu", min_time=0.0, max_repeats=2)
    assert whole["forward_microbatch"] is None and whole["microbatch"] is None


def test_rows_count_the_work_timed_and_the_gradient_costs_more(monkeypatch):
    """Catches a bench that counts other work than it times (rates from the
    wrong batch or step count, a sum of repeats taken for the best one) and a
    "grad" column that computes no gradient: with a clock that advances 0.25 s
    per reading, every timed call lasts 0.25 s, so both rates are exactly
    batch x steps / 0.25; on the real clock, a 300-step ride with its gradient
    (forward and backward passes) takes longer than the forward pass alone."""
    clock = iter(0.25 * i for i in range(100_000))
    monkeypatch.setattr(bench.time, "perf_counter", lambda: next(clock))
    row = bench.throughput("bicycle", "analytic", 3, steps=7, device="cpu", min_time=0.0, max_repeats=3)
    assert row["control_steps_per_s_forward"] == pytest.approx(3 * 7 / 0.25, rel=1e-12)
    assert row["control_steps_per_s_grad"] == pytest.approx(3 * 7 / 0.25, rel=1e-12)
    monkeypatch.undo()
    row = bench.throughput("bicycle", "analytic", 8, steps=300, device="cpu", min_time=0.0, max_repeats=3)
    assert row["grad_over_forward"] > 1.2, row


def test_mgu_backward_ab_times_both_variants_and_finds_the_same_gradient(monkeypatch):
    """The alternated comparison of the MGU's written-out backward with JAX's own: both
    variants timed, the gradients bit for bit equal; with a clock that advances 0.5 s
    per reading every timed call lasts 0.5 s, so each best time is exactly 500 ms
    (a bench that kept a sum of repeats, or timed one variant twice, fails)."""
    import mbptt_mjx.experiments.organism as organism

    (row,) = bench.mgu_backward_ab([4], rounds=1)
    assert row["identical"] is True and row["batch"] == 4 and row["steps"] == organism.OrganismConfig().task.horizon
    for k in ("written_out", "autodiff"):
        assert row[k]["grad_ms"] > 0 and row[k]["grad_over_forward"] == pytest.approx(
            row[k]["grad_ms"] / row[k]["forward_ms"])
    clock = iter(0.5 * i for i in range(100_000))
    monkeypatch.setattr(bench.time, "perf_counter", lambda: next(clock))
    (row,) = bench.mgu_backward_ab([2], rounds=2)
    assert row["written_out"]["forward_ms"] == row["autodiff"]["grad_ms"] == pytest.approx(500.0)


def test_a_time_to_target_row_of_a_fresh_process_names_its_cache_and_counts_from_launch(tmp_path, monkeypatch):
    monkeypatch.setenv("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # inherited, and recorded in the row
    tiny = {"iterations": 2, "eval_every": 1, "batch_size": 4, "val_episodes": 8, "memory_nodes": 2, "hidden": [8, 3]}
    row = bench.time_to_target_process(5.0, "analytic", 120, tiny, compile_cache=str(tmp_path / "c"), label="cold",
                                       seed=3)
    assert row["compile_cache"] == "cold" and row["iteration"] == 1 and row["seed"] == 3
    assert (row["hidden"], row["memory_nodes"]) == ([8, 3], 2)  # the actor's override reached the actor
    # the fresh process trained seed 3, not seed 0 (float32 there: this suite's float64 would not compare)
    seed0 = bench.time_to_target_process(5.0, "analytic", 120, tiny, compile_cache=str(tmp_path / "c"), label="warm")
    assert seed0["seed"] == 0 and seed0["best_validation"] != pytest.approx(row["best_validation"], rel=1e-3)
    # the POE defaults it ran with (they changed over time); the overrides win over them
    assert (row["optimizer"], row["batch_size"], row["iterations"]) == ("muon", 4, 2)
    assert row["jax_devices"] == 1  # the fresh process sees this one's devices (XLA_FLAGS unset here)
    assert row["process_seconds"] > row["seconds"] > 0  # the launch and the imports come first
    assert row["process_cpu_seconds"] > 0.5  # at least the imports and a compile
    assert any((tmp_path / "c").iterdir())
    assert row["xla_environment"]["XLA_PYTHON_CLIENT_PREALLOCATE"] == "false"
    assert set(row["xla_environment"]) <= set(bench.XLA_ENVIRONMENT)


def test_the_bench_scripts_overrides_parse_each_fields_type_and_refuse_bad_ones(script):
    assert script.parse_overrides("hidden=20x20,memory_nodes=32,lr=5e-3,unroll=30,sampling=qmc") == {
        "hidden": (20, 20), "memory_nodes": 32, "lr": 0.005, "unroll": 30, "sampling": "qmc"}
    for bad, says in (("hidden=20y20", "hidden takes integers joined by 'x'"), ("widths=3", "NAME one of"), ("lr=", "NAME=VALUE")):
        with pytest.raises(SystemExit, match=says):
            script.parse_overrides(bad)


def test_breakdown_parts_add_up_to_the_run(monkeypatch):
    import mbptt_mjx.experiments.organism as organism

    small = organism.default_train_config

    def tiny(cfg):  # the defaults, at a size a test can afford
        import dataclasses

        return dataclasses.replace(small(cfg), batch_size=4, eval_every=2, val_episodes=8, monitor_episodes=8)

    monkeypatch.setattr(organism, "default_train_config", tiny)
    row = bench.breakdown(iterations=6)
    assert row["later_chunks"] == 2 and row["eval_every"] == 2
    parts = row["to_first_validation_s"] + row["later_chunks"] * (
        row["per_chunk_train_s"] + row["per_chunk_evaluations_s"] + row["per_chunk_host_s"])
    assert parts == pytest.approx(row["total_s"], rel=0.05)
    assert min(row["first_chunk_s"], row["first_evaluations_s"], row["other_start_up_s"],
               row["per_chunk_train_s"], row["per_chunk_evaluations_s"], row["per_chunk_host_s"]) > 0
    # the first chunk and the first evaluations include their compiles; later ones do not
    assert row["first_chunk_s"] > 5 * row["per_chunk_train_s"]
    assert row["first_evaluations_s"] > 5 * row["per_chunk_evaluations_s"]


def test_the_bench_scripts_compile_cache_keeps_the_rows_programs_and_is_named(script, tmp_path):
    """`scripts/bench.py --compile-cache DIR` fills DIR with the rows' compiled programs (so that a
    second run loads them: the MJX bicycle's gradient compiles for minutes on a GPU) and names DIR in
    its JSON; a run without the option leaves the cache off."""
    import json

    from mbptt_mjx import compile_cache

    folder, out = tmp_path / "cache", tmp_path / "rows.json"
    args = ["--only", "bicycle", "--bicycle-bodies", "analytic", "--bicycle-batches", "2", "--bicycle-steps", "3"]
    try:
        assert script.main(args + ["--compile-cache", str(folder), "--out", str(out)]) == 0
    finally:
        compile_cache.enable(None)  # off; conftest's fixture gives the suite's cache back after the test
    result = json.loads(out.read_text())
    assert result["compile_cache"] == str(folder.resolve()) and result["bicycle"][0]["body"] == "analytic"
    assert len(list(folder.iterdir())) >= 2, "the forward and gradient programs were not kept"
    assert script.main(args + ["--out", str(out)]) == 0
    assert "compile_cache" not in json.loads(out.read_text())


def test_the_bench_scripts_compile_only_rows_fill_the_cache_that_a_timed_run_then_loads(script, tmp_path, capsys,
                                                                                       monkeypatch):
    """`scripts/bench.py --bicycle-compile-only` compiles each bicycle row's programs into the cache
    and times nothing, without preallocating a GPU's memory (processes run side by side); a timed
    run of the same rows then compiles nothing new (the cache holds no more entries after it: the
    same programs were found), and the option without a cache is refused naming what is missing."""
    import json
    import os

    from mbptt_mjx import compile_cache

    folder, out = tmp_path / "cache", tmp_path / "rows.json"
    args = ["--only", "bicycle", "--bicycle-bodies", "analytic", "--bicycle-batches", "2", "--bicycle-steps", "4",
            "--compile-cache", str(folder), "--out", str(out)]
    monkeypatch.delenv("XLA_PYTHON_CLIENT_PREALLOCATE", raising=False)
    try:
        assert script.main(args + ["--bicycle-compile-only"]) == 0
        assert os.environ["XLA_PYTHON_CLIENT_PREALLOCATE"] == "false"
        (row,) = json.loads(out.read_text())["bicycle"]
        assert row["compiled_only"] and row["compile_s_grad"] > 0 and "grad_over_forward" not in row
        kept = sorted(p.name for p in folder.iterdir())
        assert len(kept) >= 2, "the forward and gradient programs were not kept"
        assert script.main(args) == 0
        (row,) = json.loads(out.read_text())["bicycle"]
        assert row["grad_over_forward"] > 0 and "compiled_only" not in row
        assert sorted(p.name for p in folder.iterdir()) == kept, "the timed run compiled programs anew"
    finally:
        compile_cache.enable(None)  # off; conftest's fixture gives the suite's cache back after the test
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        script.main(["--only", "bicycle", "--bicycle-compile-only"])
    assert e.value.code == 2 and "--bicycle-compile-only keeps the compiled programs in --compile-cache DIR" \
        in capsys.readouterr().err


def test_the_bench_scripts_bicycle_unroll_reaches_the_rows_and_refuses_a_count_below_one(script, tmp_path, capsys):
    """`--bicycle-unroll K` times the rollout with K control steps per loop iteration (each row says
    so); K must be a positive integer, and the error names the value given."""
    import json

    out = tmp_path / "rows.json"
    assert script.main(["--only", "bicycle", "--bicycle-bodies", "analytic", "--bicycle-batches", "2",
                        "--bicycle-steps", "4", "--bicycle-unroll", "2", "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["bicycle"]
    assert row["unroll"] == 2 and row["grad_over_forward"] > 0
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        script.main(["--only", "bicycle", "--bicycle-unroll", "0"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "argument --bicycle-unroll: expected a positive integer, got 0" in err


def test_cpu_timings_name_the_widest_vector_extension_of_the_host():
    # two hosts that both read "AMD EPYC, 2 cores" trained 2.7x apart: the rows must tell them apart
    epyc = "processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse2 avx avx2 fma {}\n"
    assert cpu_vector_isa(epyc.format("avx512f avx512bw")) == "avx512"
    assert cpu_vector_isa(epyc.format("")) == "avx2"
    assert cpu_vector_isa("processor\t: 0\nFeatures\t: fp asimd evtstrm\n") == "neon"
    assert cpu_vector_isa("processor\t: 0\nflags\t\t: fpu sse2\n") is None
    assert cpu_vector_isa("") is None
    assert cpu_model(epyc.format("")) == "AMD EPYC" and cpu_model("flags\t: avx\n") is None
    name = bench.device_name()  # this host: the CPU (CI has no GPU)
    isa = cpu_vector_isa()
    assert name.startswith("cpu (") and (isa is None or name.endswith(f", {isa})"))


def test_the_imports_row_times_each_step_of_a_fresh_process_and_names_the_versions():
    """bench.imports: every step timed inside a fresh process, the process's wall time covering them
    all, and the versions those processes imported (this interpreter's)."""
    import jax
    import ml_dtypes
    import numpy

    row = bench.imports(repeats=2)
    steps = ("numpy", "ml_dtypes", "jax", "backend", "mbptt_mjx")
    assert row["repeats"] == 2 and row["versions"] == {"numpy": numpy.__version__, "ml_dtypes": ml_dtypes.__version__,
                                                      "jax": jax.__version__}
    for k in (*steps, "process"):
        assert 0 < row["best_s"][k] <= row["median_s"][k]
    assert sum(row["best_s"][k] for k in steps) < row["median_s"]["process"]


def test_the_two_passes_are_timed_in_alternate_rounds_at_least_twice_and_at_most_max_repeats():
    calls = []
    fns = [lambda: calls.append("forward"), lambda: calls.append("grad")]
    best = bench.best_seconds_each(fns, min_time=0.0, max_repeats=10)
    assert calls == ["forward", "grad"] * 2 and len(best) == 2 and all(0 <= t < 1 for t in best)
    calls.clear()
    bench.best_seconds_each(fns, min_time=float("inf"), max_repeats=3)
    assert calls == ["forward", "grad"] * 3
