"""The upper bounds on a sensing organism's POE score (mbptt_mjx.tasks.organism_sensing):
checked against the task module's own omniscient organism and stand-still formula, and
against each other (more information never scores less)."""

import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx.tasks import organism_sensing as S
from mbptt_mjx.tasks.organism import Food, OrganismTaskConfig, omniscient_return, stand_still_return

TASK = S.SensingTask()
# coarse grids: seconds on a CPU; the committed run uses finer ones
COARSE = dict(radii=40, angles=180)


def test_tail_matches_the_task_modules_omniscient_organism():
    """tail(L, r) + L z is the omniscient return of :mod:`mbptt_mjx.tasks.organism` from a pile r away."""
    tail = S.Tail(TASK)
    cfg = OrganismTaskConfig()
    for r, z in [(0.0, 0.3), (0.13, -0.2), (1.7, 0.0), (3.99, 0.5), (5.6, -0.5)]:
        food = Food(jnp.array([r * 0.6, -r * 0.8]), jnp.array(z))
        want = float(omniscient_return(cfg, jnp.zeros(2), food))
        assert TASK.horizon * z + float(tail(TASK.horizon, np.array(r))) == pytest.approx(want, abs=2e-5)


def test_the_integral_gives_the_omniscient_expectation():
    """The polar integral over the pile's law reproduces the omniscient organism's 25.21
    (DESIGN.md; the Monte Carlo of tasks.organism over 200,000 starts: 25.215 +- 0.010)."""
    assert S.omniscient_expectation(TASK, radii=400, angles=720) == pytest.approx(25.2104, abs=2e-3)


def test_first_move_bound_is_stand_still_then_omniscient():
    """The blind first move is best spent standing still, so the bound is the exact
    stand-still reward of one step (10.733 / 30) plus the omniscient organism over 29 steps."""
    out = S.first_move_bound(TASK, speeds=[0.05, 0.2], degrees=[0, 20, 45], **COARSE)
    assert all(s == 0 for s in out["best_speed"])
    short = S.omniscient_expectation(S.SensingTask(horizon=TASK.horizon - 1), **COARSE)
    assert out["bound"] == pytest.approx(stand_still_return(OrganismTaskConfig()) / 30 + short, abs=2e-3)


def test_more_information_scores_more():
    """omniscient > pile revealed after one move > after two > standing still twice, then revealed."""
    omni = S.omniscient_expectation(TASK, **COARSE)
    first = S.first_move_bound(TASK, speeds=[0.2], degrees=[0, 45], **COARSE)["bound"]
    second = S.second_move_bound(TASK, first_speeds=(0.01, 0.2), first_degrees=[0, 45],
                                 second_speeds=(0.2,), second_degrees=np.arange(0, 360, 15), **COARSE)
    blind = 2 * stand_still_return(OrganismTaskConfig()) / 30 + S.omniscient_expectation(
        S.SensingTask(horizon=TASK.horizon - 2), **COARSE)
    assert omni - 0.5 > first > second["bound"] > blind + 0.1
    # a small probe first beats standing still: it tells the pile up to its mirror image
    assert max(second["best_first_speed"]) > 0


def test_second_move_bound_without_a_probe_is_blind_twice():
    """With standing still as the only first move, the second is chosen on |c| alone, like
    the first-move bound's, so it stands still too: two stand-still steps, then omniscient."""
    out = S.second_move_bound(TASK, first_speeds=(), second_speeds=(0.2,), second_degrees=[0, 30], **COARSE)
    blind = 2 * stand_still_return(OrganismTaskConfig()) / 30 + S.omniscient_expectation(
        S.SensingTask(horizon=TASK.horizon - 2), **COARSE)
    assert out["bound"] == pytest.approx(blind, abs=2e-3)
    assert out["first_candidates"] == 1


@pytest.mark.parametrize("kw, match", [(dict(horizon=2), "horizon"), (dict(max_speed=0.0), "max_speed"),
                                       (dict(length_scale=-1.0), "length_scale")])
def test_bad_task_is_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        S.SensingTask(**kw)


def test_script_writes_the_bounds_and_the_trained_seeds(tmp_path):
    import json

    from script_loader import load_script

    mod = load_script("organism_sensing_bound")
    out = tmp_path / "b.json"
    assert mod.main(["--radii", "20", "--angles", "72", "--fine-radii", "40", "--fine-angles", "90", "--first-speeds", "0.01", "--second-step", "30",
                     "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["omniscient_expectation"] > d["first_move_bound"] > d["second_move_bound"]
    assert {r["sample"] for r in d["trained"]} == {"fresh_eval_20000_seed1", "fresh_eval_20000_seed2"}
    row = d["trained"][0]
    assert row["expected_mean"] == pytest.approx(d["omniscient_expectation"] - row["gap_mean"])
    with pytest.raises(SystemExit):
        mod.main(["--first-speeds", "0.5"])
