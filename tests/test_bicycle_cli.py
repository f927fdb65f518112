"""`mbptt bicycle simulate/train/eval`: outputs and clear failures (in-process)."""

import json
import math

import numpy as np
import pytest

from mbptt_mjx.cli import main
from mbptt_mjx.bodies import randlov as phys


def run(capsys, *argv):
    rc = main(["bicycle", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_simulate_json_arrays_and_fallen_at(capsys):
    rc, out, _ = run(capsys, "simulate", "--model", "analytic", "--torque", "0", "--lean", "0.01",
                     "--steps", "200", "--json")
    assert rc == 0
    res = json.loads(out)
    for k in ("omega", "omega_dot", "theta", "theta_dot", "x_f", "y_f", "x_b", "y_b", "psi"):
        assert len(res[k]) == 201, k
    assert res["x_b"][0] == 0 and res["y_b"][0] == 0 and res["x_f"][0] == 0
    assert res["y_f"][0] == pytest.approx(1.11) and res["psi"][0] == 0 and res["omega"][0] == 0
    om = np.abs(res["omega"])
    fa = res["fallen_at"]
    assert fa is not None and om[fa] > math.pi / 15 and np.all(om[:fa] <= math.pi / 15)
    ref = phys.simulate(phys.BicycleParams(), phys.initial_state(), 0.0, 0.01, 200)
    np.testing.assert_allclose(res["theta"], np.asarray(ref.theta), rtol=1e-12, atol=1e-15)


def test_simulate_never_fallen_and_omega0(capsys):
    rc, out, _ = run(capsys, "simulate", "--steps", "5", "--json")
    assert rc == 0 and json.loads(out)["fallen_at"] is None
    rc, out, _ = run(capsys, "simulate", "--steps", "3", "--omega0", "0.3", "--json")
    res = json.loads(out)
    assert res["omega"][0] == 0.3 and res["fallen_at"] == 0


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--steps", "0"], "expected a positive integer"),
    (["simulate", "--steps", "-3"], "expected a positive integer"),
    (["simulate", "--steps", "10", "--omega0", "nan"], "expected a finite number"),
    (["train", "--penalties", "theta,speed"], "unknown penalty 'speed'"),
    (["train", "--goal-angle", "200"], "between 0 and 180"),
])
def test_argument_errors_exit_2_with_a_message(capsys, argv, message):
    with pytest.raises(SystemExit) as e:
        main(["bicycle", *argv])
    assert e.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("cmd", [["simulate", "--steps", "5"], ["train", "--iterations", "1"]])
@pytest.mark.parametrize("option", ["--body", "--model"])  # --model: the alias of --body
def test_unknown_body_is_refused(capsys, cmd, option, tmp_path):
    with pytest.raises(SystemExit) as e:
        main(["bicycle", *cmd, option, "bogus", *(["--out", str(tmp_path)] if cmd[0] == "train" else [])])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "invalid choice: 'bogus'" in err and "analytic" in err.split("invalid choice")[1]


def test_train_then_eval(capsys, tmp_path):
    out = tmp_path / "run"
    rc, stdout, err = run(capsys, "train", "--model", "analytic", "--iterations", "2", "--batch-size", "4",
                          "--steps", "20", "--val-episodes", "4", "--eval-every", "1", "--seeds", "2",
                          "--out", str(out), "--no-progress", "--json", "--goal-angle", "0", "--remat")
    assert rc == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    from mbptt_mjx import checkpoint as ckpt

    assert ckpt.load_meta(ckpt.resolve(out))["train"]["remat"] is True  # --remat reached the training config
    assert metrics["curve"]["iteration"] == [1, 2]
    assert len(metrics["per_seed_final_validation_reward"]) == 2
    assert metrics["config"]["task"]["horizon"] == 20
    assert json.loads(stdout)["final_validation_reward"] == pytest.approx(metrics["final_validation_reward"])

    rc, stdout, err = run(capsys, "eval", str(out), "--episodes", "3", "--seed", "5", "--goal-distance", "1",
                          "--goal-radius", "0.5", "--steps", "50", "--json")
    assert rc == 0, err
    res = json.loads(stdout)
    # the barely trained actor rides straight from the exact upright start: the goal 1 m ahead is reached
    assert res["goal_reached_fraction"] == 1.0 and res["balanced_fraction"] == 1.0
    assert 0.0 < res["mean_progress_ratio"] <= 1.0 and res["steps"] == 50 and len(res["per_seed"]) == 2

    rc, _, err = run(capsys, "train", "--iterations", "1", "--out", str(out))
    assert rc == 2 and "already holds a run" in err


def test_a_contact_time_constant_out_of_range_is_refused_before_the_run_folder(capsys, tmp_path):
    rc, _, err = run(capsys, "train", "--body", "mjx-randlov", "--contact-timeconst", "0.004",
                     "--out", str(tmp_path / "r"))
    assert rc == 2 and "contact time constant must be between 0.01 s" in err and "got 0.004" in err
    assert not (tmp_path / "r").exists()
    rc, _, err = run(capsys, "train", "--contact-timeconst", "0.02", "--out", str(tmp_path / "r"))
    assert rc == 2 and "the analytic body has no tyre contacts" in err


def test_truncate_must_divide_steps(capsys, tmp_path):
    rc, _, err = run(capsys, "train", "--steps", "100", "--truncate", "30", "--out", str(tmp_path / "r"))
    assert rc == 2 and "--truncate 30 must divide --steps 100" in err


def test_eval_of_a_missing_checkpoint_fails_clearly(capsys, tmp_path):
    rc, _, err = run(capsys, "eval", str(tmp_path / "nothing"))
    assert rc == 2 and "nothing" in err
