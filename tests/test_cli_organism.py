"""`mbptt organism ...` end to end: outputs, resume, and bad input that loses nothing."""

import argparse
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mbptt_mjx.cli import main

FAST = ["--task", "fixed", "--memory", "mgu", "--memory-nodes", "3", "--hidden", "8", "--horizon", "10",
        "--batch-size", "8", "--eval-every", "20", "--val-episodes", "64", "--no-progress"]


def run_cli(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    code = main(["organism", "train", *FAST, "--iterations", "40", "--seeds", "2", "--seed", "5",
                 "--out", str(out), "--json"])
    assert code == 0
    return out


def test_train_writes_metrics_checkpoints_and_figures(trained):
    m = json.loads((trained / "metrics.json").read_text())
    assert len(m["per_seed_final_validation_reward"]) == 2
    assert m["final_validation_reward"] == pytest.approx(sum(m["per_seed_final_validation_reward"]) / 2)
    assert m["curve"]["iteration"] == [20, 40]
    assert len(m["curve"]["validation_reward"]) == 2 and len(m["curve"]["validation_reward"][0]) == 2
    # the divergence guard is on by default: its monitor scores and rollbacks are recorded
    assert len(m["curve"]["monitor_reward"]) == 2 and isinstance(m["rollbacks"], list)
    assert (trained / "learning_curve.png").stat().st_size > 1000
    assert (trained / "trajectories.png").stat().st_size > 1000
    assert sorted(p.name for p in (trained / "checkpoints").iterdir()) == ["ckpt_00000020.npz", "ckpt_00000040.npz"]


def test_eval_prints_one_json_object_and_accepts_folder_or_file(trained, capsys):
    code, out, _ = run_cli(["organism", "eval", str(trained), "--episodes", "50", "--seed", "3", "--json"], capsys)
    assert code == 0
    r = json.loads(out)
    assert set(r) >= {"mean_reward", "per_seed", "stderr", "episodes"}
    assert r["episodes"] == 50 and len(r["per_seed"]) == 2
    assert r["mean_reward"] == pytest.approx(sum(r["per_seed"]) / 2)
    assert 0 < r["stderr"] < 2
    # fixed food lies at z = 0: no height to take out, the adjusted keys are the sample's own
    assert r["food_height_return_mean"] == 0.0
    assert r["mean_reward_height_adjusted"] == r["mean_reward"] and r["per_seed_height_adjusted"] == r["per_seed"]
    code, out2, _ = run_cli(["organism", "eval", str(trained / "checkpoints" / "ckpt_00000040.npz"),
                             "--episodes", "50", "--seed", "3", "--json"], capsys)
    assert json.loads(out2)["mean_reward"] == r["mean_reward"]  # same sample, same checkpoint
    code, out3, _ = run_cli(["organism", "eval", str(trained), "--episodes", "50", "--seed", "4", "--json"], capsys)
    assert json.loads(out3)["mean_reward"] != r["mean_reward"]  # a fresh sample


def test_eval_takes_the_samples_pile_heights_out_of_the_adjusted_mean():
    """Catches `_height_adjusted` keys that subtract the wrong offset, or none: on POE they are
    the sample's own per-seed means less horizon x the drawn piles' mean height (recomputed here
    from the draw), and, the heights being most of an episode's spread, their standard errors
    are smaller than the sample's."""
    import jax

    from mbptt_mjx.commands.organism import evaluate
    from mbptt_mjx.experiments.organism import OrganismConfig, make_env
    from mbptt_mjx.learn.train import TrainConfig, make_train
    from mbptt_mjx.policy import ActorConfig
    from mbptt_mjx.tasks.organism import OrganismTaskConfig

    env = make_env(OrganismConfig(task=OrganismTaskConfig(horizon=10), memory_nodes=3))
    train = make_train(env, ActorConfig(hidden=(8,)), TrainConfig(batch_size=8, val_episodes=16))
    r = evaluate(train, train.init([0, 1]), episodes=500, seed=7)
    z = np.asarray(train.draw(jax.random.key(7), 500).task.z)
    assert r["food_height_return_mean"] == pytest.approx(10 * z.mean(), rel=1e-5)
    assert abs(r["food_height_return_mean"]) > 0.01  # this sample's piles do sit off their mean height
    np.testing.assert_allclose(r["per_seed_height_adjusted"], np.asarray(r["per_seed"]) - 10 * z.mean(),
                               rtol=0, atol=1e-5)
    assert r["mean_reward_height_adjusted"] == pytest.approx(r["mean_reward"] - 10 * z.mean(), abs=1e-5)
    assert r["stderr_height_adjusted"] < 0.7 * r["stderr"], (r["stderr_height_adjusted"], r["stderr"])
    assert all(a < b for a, b in zip(r["per_seed_stderr_height_adjusted"], r["per_seed_stderr"]))


def test_the_height_script_gives_committed_evaluations_the_evals_own_adjusted_numbers(tmp_path):
    """Catches a script that redraws another sample than the eval drew (another key split, the body's
    or memory's draws mixed in) or subtracts another offset: fed an eval's output as a committed
    sweep entry, it returns the eval's own `_height_adjusted` numbers, for an actor with another memory
    than the one it redraws with; a record of another horizon is skipped, saying why; its table and
    JSON name every record."""
    from script_loader import load_script

    from mbptt_mjx.commands.organism import evaluate
    from mbptt_mjx.experiments.organism import OrganismConfig, make_env
    from mbptt_mjx.learn.train import TrainConfig, make_train
    from mbptt_mjx.policy import ActorConfig
    from mbptt_mjx.tasks.organism import OrganismTaskConfig

    script = load_script("organism_height_adjusted")
    train = make_train(make_env(OrganismConfig(memory_nodes=2)), ActorConfig(hidden=(4,)),
                       TrainConfig(batch_size=8, val_episodes=16))
    ev = evaluate(train, train.init([0, 1]), episodes=300, seed=9)
    got = script.adjust(ev)
    assert got["mean_reward_height_adjusted"] == pytest.approx(ev["mean_reward_height_adjusted"], abs=1e-5)
    assert got["lowest_seed_height_adjusted"] == pytest.approx(min(ev["per_seed_height_adjusted"]), abs=1e-5)
    assert got["food_height_return_mean"] == pytest.approx(ev["food_height_return_mean"], abs=1e-6)
    short = make_train(make_env(OrganismConfig(task=OrganismTaskConfig(horizon=10), memory_nodes=2)),
                       ActorConfig(hidden=(4,)), TrainConfig(batch_size=8, val_episodes=16))
    other = evaluate(short, short.init([0]), episodes=300, seed=9)
    assert "another task law or horizon" in script.adjust(other)["skipped"]
    sweep = tmp_path / "sweep.json"
    sweep.write_text(json.dumps([{"name": "a", "fresh_eval_300_seed9": ev}, {"name": "b", "fresh_eval_300_seed9": other}]))
    out = tmp_path / "adjusted.json"
    assert script.main([str(sweep), "--out", str(out)]) == 0
    written = json.loads(out.read_text())
    assert [r["entry"] for r in written["rows"]] == ["a", "b"] and "skipped" in written["rows"][1]
    assert written["samples"]["300_seed9"]["food_height_return_mean"] == pytest.approx(ev["food_height_return_mean"])


def test_the_sample_spread_script_scores_each_sample_as_eval_does(trained, tmp_path, capsys):
    from script_loader import load_script

    script = load_script("organism_sample_spread")
    out = tmp_path / "spread.json"
    assert script.main([str(trained), "--samples", "3,4,7", "--own-samples", "7,3", "--episodes", "50",
                        "--out", str(out), "--plot", str(tmp_path / "spread.png")]) == 0
    assert (tmp_path / "spread.png").stat().st_size > 1000
    capsys.readouterr()
    written = json.loads(out.read_text())
    by_sample = {r["sample"]: r for r in written["samples"]}
    assert sorted(by_sample) == [3, 4, 7]
    for s in (3, 7):  # each sample's numbers are `mbptt organism eval --seed S`'s
        code, text, _ = run_cli(["organism", "eval", str(trained), "--episodes", "50", "--seed", str(s), "--json"], capsys)
        ev = json.loads(text)
        assert by_sample[s]["per_seed"] == ev["per_seed"] and by_sample[s]["mean_reward"] == ev["mean_reward"]
    own = written["summary"]["own_sample_reading"]
    # seed 0 of the run on sample 7, seed 1 on sample 3
    assert own["per_seed"] == [by_sample[7]["per_seed"][0], by_sample[3]["per_seed"][1]]
    assert own["sample_of_each_seed"] == [7, 3]
    with pytest.raises(SystemExit):  # two seeds, three own samples
        script.main([str(trained), "--samples", "3,4,7", "--own-samples", "3,4,7", "--episodes", "50"])
    with pytest.raises(SystemExit):  # an own sample that is not scored
        script.main([str(trained), "--samples", "3,4", "--own-samples", "3,9", "--episodes", "50"])
    capsys.readouterr()
    with pytest.raises(SystemExit):
        script.main([str(trained), "--samples", "5-2"])
    assert "expected seeds like 1-20 or 1,2,5, got '5-2'" in capsys.readouterr().err


def test_the_sample_spread_summary_counts_the_samples_that_meet_each_target():
    from script_loader import load_script

    script = load_script("organism_sample_spread")
    # means 24.275, 24.05, 24.075 and exactly 24.2 (at the line counts as met)
    per_sample = {1: [24.3, 24.25], 2: [24.1, 24.0], 3: [24.3, 23.85], 4: [24.2, 24.2]}
    adjusted = {1: 24.21, 2: 24.19, 3: 24.25, 4: 24.2}
    rows = [{"sample": s, "per_seed": v, "mean_reward_height_adjusted": adjusted[s]} for s, v in per_sample.items()]
    got = script.summarise(rows, {0: 3, 1: 1})
    assert got["samples"] == 4
    assert got["samples_with_mean_at_least_24.2"] == 2
    assert got["samples_with_every_seed_at_least_23.9"] == 3
    assert got["samples_meeting_both"] == 2
    assert got["lowest_seed_anywhere"] == 23.85
    assert got["mean_over_samples"] == pytest.approx((24.275 + 24.05 + 24.075 + 24.2) / 4)
    assert got["own_sample_reading"]["per_seed"] == [24.3, 24.25]
    assert got["own_sample_reading"]["meets_both"] is True
    assert got["height_adjusted"]["samples_with_mean_at_least_24.2"] == 3
    assert got["height_adjusted"]["lowest_sample_mean"] == 24.19
    one = script.summarise([{"sample": 1, "per_seed": [24.3]}], None)
    assert one["sd_of_the_sample_mean"] is None and "height_adjusted" not in one
    assert script.seed_list("3,1-2") == [3, 1, 2]  # the order given: the own-sample reading pairs by it
    with pytest.raises(argparse.ArgumentTypeError, match="distinct"):
        script.seed_list("1,2,1")


def test_resume_extends_a_run_like_an_uninterrupted_one(tmp_path, capsys):
    # a constant learning rate: extending 20 -> 40 iterations equals 40 at once
    # (a cosine schedule is recomputed over the new total; see test_organism)
    const = [*FAST, "--schedule", "constant"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["organism", "train", *const, "--iterations", "40", "--out", str(a)]) == 0
    assert main(["organism", "train", *const, "--iterations", "20", "--out", str(b)]) == 0
    assert main(["organism", "train", *const, "--iterations", "40", "--out", str(b), "--resume"]) == 0
    ma = json.loads((a / "metrics.json").read_text())
    mb = json.loads((b / "metrics.json").read_text())
    assert mb["curve"]["iteration"] == [20, 40]
    np.testing.assert_allclose(mb["curve"]["validation_reward"], ma["curve"]["validation_reward"], rtol=1e-9)
    # without --resume the finished run is refused, not overwritten
    code, _, err = run_cli(["organism", "train", *const, "--iterations", "40", "--out", str(b)], capsys)
    assert code == 2 and "already holds a run" in err
    assert json.loads((b / "metrics.json").read_text()) == mb


def test_bad_input_fails_clearly(tmp_path, capsys, trained):
    # unknown memory type and non-positive batch: argparse names the value and the choices
    for args, needle in [(["--memory", "rnn"], "invalid choice: 'rnn'"),
                         (["--batch-size", "0"], "expected a positive integer, got 0"),
                         (["--gate-bias", "-1"], "expected a number >= 0, got -1"),
                         (["--sampling", "sobol"], "invalid choice: 'sobol'"),
                         (["--rollback", "-0.5"], "expected a number >= 0, got -0.5")]:
        with pytest.raises(SystemExit) as e:
            main(["organism", "train", *args, "--out", str(tmp_path / "x")])
        assert e.value.code == 2
        assert needle in capsys.readouterr().err
    # missing and corrupt checkpoints
    code, _, err = run_cli(["organism", "eval", str(tmp_path / "nope.npz")], capsys)
    assert code == 2 and "does not exist" in err
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a checkpoint")
    code, _, err = run_cli(["organism", "eval", str(bad)], capsys)
    assert code == 2 and "corrupt" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = run_cli(["organism", "eval", str(empty)], capsys)
    assert code == 2 and "holds no checkpoint" in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write to read-only folders")
def test_unwritable_output_folder(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    code, _, err = run_cli(["organism", "train", *FAST, "--iterations", "20", "--out", str(ro / "run")], capsys)
    assert code == 2 and "not writable" in err


def test_output_path_that_is_a_file_is_refused_and_kept(tmp_path, capsys):
    f = tmp_path / "results.txt"
    f.write_text("earlier results")
    code, _, err = run_cli(["organism", "train", *FAST, "--iterations", "20", "--out", str(f / "run")], capsys)
    assert code == 2 and "not writable" in err
    assert f.read_text() == "earlier results"


def test_help_lists_the_command_groups():
    r = subprocess.run([sys.executable, "-m", "mbptt_mjx.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    for g in ("organism", "bicycle", "maze"):
        assert g in r.stdout


def test_importing_the_mjx_body_keeps_stdout_clean_for_json():
    # mujoco.mjx prints "Failed to import warp" on stdout; --json output must stay one object
    r = subprocess.run([sys.executable, "-c", "import mbptt_mjx.bodies.point_mass_mjx"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
