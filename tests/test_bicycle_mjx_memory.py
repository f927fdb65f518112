"""`mbptt bicycle train/eval` on an MJX body with a memory cell, end to end through the CLI (a file
of its own: its MJX compiles take a few minutes on the 2-core CPU, which pytest-xdist's --dist loadfile can
then run beside the other MJX bicycle tests)."""


def _cli(capsys, *argv):
    from mbptt_mjx.cli import main

    rc = main(["bicycle", *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_train_and_eval_an_mjx_body_with_a_memory_cell(capsys, tmp_path):
    """`train --body mjx-randlov --memory mgu` and `eval` of its checkpoint work as for the analytic
    body: the same eval JSON keys, the memory reaching the run's config and the actor (the
    observation 6 + m wide, the actions 2 + 2m). (`compare`'s controlled ride with a memory:
    tests/test_experiments_bicycle.py, on the analytic body, which costs no MJX compile.)"""
    import json

    from mbptt_mjx import checkpoint as ckpt

    run = tmp_path / "run"
    rc, _, err = _cli(capsys, "train", "--body", "mjx-randlov", "--memory", "mgu", "--memory-nodes", "2",
                      "--iterations", "1", "--batch-size", "2", "--steps", "4", "--val-episodes", "2",
                      "--eval-every", "1", "--out", str(run), "--no-progress", "--contact-timeconst", "0.02")
    assert rc == 0, err
    meta = ckpt.load_meta(ckpt.resolve(run))
    assert meta["config"]["memory"] == "mgu" and meta["config"]["memory_nodes"] == 2
    rc, out, err = _cli(capsys, "eval", str(run), "--body", "mjx-randlov", "--episodes", "2", "--steps", "6", "--json")
    assert rc == 0, err
    res = json.loads(out)
    assert {"balanced_fraction", "mean_progress_ratio", "goal_reached_fraction", "per_seed", "steps",
            "goal_distance", "body", "speed"} <= set(res)
    assert res["body"] == "mjx-randlov" and res["steps"] == 6 and res["episodes"] == 2
    from mbptt_mjx.commands.bicycle import rebuild
    from mbptt_mjx.commands.common import load_checkpoint

    train, ts, _ = load_checkpoint(str(run), rebuild)
    assert (train.env.obs_size, train.env.action_size) == (8, 6) and train.env.m == 2
