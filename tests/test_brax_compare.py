"""scripts/compare_brax.py and mbptt_mjx/baselines/brax_compare.py without training anything:
the recorder's times, targets and stops, the settings' checks and the script's errors.
Needs neither Brax nor JAX (the training itself is the script's run, docs/baselines.md)."""

import re
import sys

import pytest

from mbptt_mjx.baselines.brax_compare import Recorder, apg_settings, ppo_settings, run_compare
from mbptt_mjx.baselines.config import BraxCompareConfig
from script_loader import load_script


def test_the_recorder_times_each_target_at_its_first_validation_without_validation_time():
    rec = Recorder("apg", [23, 20, 22], budget_s=1e9, stop_at_last=True)
    rec.t0 -= 10.0  # ten seconds since the learner started
    rec.eval_s = 2.0  # of which the recorder measured 2 s of validation itself
    assert rec.add(1_000, 19.9) is False and all(v is None for v in rec.reached.values())
    assert rec.add(2_000, 21.0, reported_eval_s=1.5) is False  # the learner's own 1.5 s of evaluations
    hit = rec.reached["20"]
    assert hit["env_steps"] == 2_000 and hit["wall_s"] - hit["train_s"] == pytest.approx(3.5)
    assert 10.0 <= hit["wall_s"] < 20.0 and rec.reached["22"] is None
    assert rec.add(3_000, 23.4, reported_eval_s=1.5) is True and rec.stopped == "reached 23"
    assert rec.reached["22"]["env_steps"] == rec.reached["23"]["env_steps"] == 3_000
    out = rec.result(extra=1)
    assert out["best"]["value"] == 23.4 and out["final"]["env_steps"] == 3_000 and out["extra"] == 1
    assert out["curve"]["env_steps"] == [1_000, 2_000, 3_000]
    wall, train = out["curve"]["wall_s"], out["curve"]["train_s"]
    assert [w - t for w, t in zip(wall, train)] == pytest.approx([2.0, 3.5, 3.5])


def test_the_recorder_stops_at_the_budget_or_goes_on_past_the_last_target():
    rec = Recorder("ppo", [20], budget_s=5.0, stop_at_last=False)
    assert rec.add(10, 21.0) is False and rec.reached["20"]["env_steps"] == 10  # reached, but go on
    rec.t0 -= 6.0
    assert rec.add(20, 22.0) is True and rec.stopped == "time budget (5 s) spent"


def test_the_settings_give_brax_what_the_recipe_says():
    cfg = BraxCompareConfig(apg_updates=1_050, apg_eval_every=100, ppo_steps=3_500_000, ppo_eval_every=1_000_000)
    apg = apg_settings(cfg)
    # the tuned window: one 30-step episode (docs/baselines.md, "Tuning APG")
    assert (apg["num_envs"], apg["horizon_length"], apg["learning_rate"]) == (300, 30, 3e-3)
    assert apg["policy_updates"] == 1_000 and apg["num_evals"] == 11  # whole epochs of 100 updates
    assert apg["num_eval_envs"] == 10_000 and apg["deterministic_eval"] and apg["episode_length"] == 30
    ppo = ppo_settings(cfg)
    assert ppo["num_timesteps"] == 3_000_000 and ppo["num_evals"] == 4 and ppo["normalize_observations"]


@pytest.mark.parametrize("kwargs, match", [
    ({"body": "rigid"}, r"unknown body 'rigid'; choose one of analytic, mjx"),
    ({"apg_lr": 0.0}, r"apg-lr must be a positive number, got 0.0"),
    ({"apg_envs": 2.5}, r"apg-envs must be a positive integer, got 2.5"),
    ({"seed": -1}, r"seed must be an integer >= 0, got -1"),
    ({"apg_decay": 1.5}, r"apg-decay must be in \(0, 1\], got 1.5"),
    ({"ppo_envs": 300}, r"ppo-batch x ppo-minibatches \(256 x 8\) must be a multiple of ppo-envs \(300\)"),
])
def test_bad_settings_name_the_value_and_what_is_allowed(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BraxCompareConfig(**kwargs)


def test_run_compare_refuses_an_unknown_learner_before_training():
    with pytest.raises(ValueError, match=r"unknown learner\(s\) \['sac'\]; choose from bptt, apg, ppo"):
        run_compare(BraxCompareConfig(), ["bptt", "sac"])


def _script():
    return load_script("compare_brax")


@pytest.mark.parametrize("argv, match", [
    (["--only", "bptt,sac"], r"unknown learner\(s\) \['sac'\]; choose from bptt, apg, ppo"),
    (["--targets", "20,x"], r"expected comma-separated validation rewards, got '20,x' \(expected a finite number"),
    (["--budget-s", "-3"], r"expected a positive number, got -3"),
    (["--body", "rigid"], r"invalid choice: 'rigid'"),
])
def test_the_script_rejects_bad_options_naming_them(argv, match, capsys):
    with pytest.raises(SystemExit) as e:
        _script().parse(argv)
    assert e.value.code == 2
    assert re.search(match, capsys.readouterr().err)


def test_the_script_exits_2_on_bad_settings_and_without_brax(monkeypatch, capsys):
    script = _script()
    assert script.main(["--ppo-envs", "300"]) == 2
    assert "must be a multiple of ppo-envs (300)" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "brax", None)  # as if Brax were not installed
    assert script.main(["--budget-s", "1"]) == 2
    assert "Brax is not installed; see docs/baselines.md" in capsys.readouterr().err


def test_the_script_exits_2_naming_a_compilation_cache_it_cannot_use(monkeypatch, tmp_path, capsys):
    """--compile-cache is checked before any learner trains (a file where the folder should be)."""
    import types

    monkeypatch.setitem(sys.modules, "brax", types.ModuleType("brax"))  # past the check for Brax
    (tmp_path / "f").write_text("not a folder")
    assert _script().main(["--compile-cache", str(tmp_path / "f"), "--budget-s", "1"]) == 2
    assert re.search(r"cannot use '.*f' as the compilation cache", capsys.readouterr().err)


def test_the_plot_leaves_out_the_points_a_log_axis_cannot_show():
    """Brax's curves start with the untrained actor at 0 environment steps: on the log axis
    matplotlib clipped it to a tiny x and drew a false plateau up to the first real point."""
    script = _script()
    assert script.on_log_axis([0, 1_800_000, 3_600_000], [8.7, 16.0, 17.5]) == ([1_800_000, 3_600_000], [16.0, 17.5])
    assert script.on_log_axis([2.5, 13.3], [8.7, 16.0]) == ([2.5, 13.3], [8.7, 16.0])
