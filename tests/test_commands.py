"""The `mbptt` commands' results and exit codes: stdout JSON parsed and checked
against an independent recomputation from the checkpoint, 130 on Ctrl-C with
the last checkpoint kept, 2 on NaN, and an unwritable folder refused also when
the tests run as root (as CI does)."""

import json
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx import checkpoint as ckpt
from mbptt_mjx.cli import main
from mbptt_mjx.learn.train import TrainConfig
from script_loader import load_script

FAST = ["--task", "fixed", "--memory", "none", "--hidden", "6", "--steps", "10", "--batch-size", "8",
        "--eval-every", "10", "--val-episodes", "32", "--no-progress", "--no-figures"]


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def _trainer_and_state(run_dir, group, **changes):
    """(trainer, train state, meta) of a run folder, rebuilt as the command does."""
    from mbptt_mjx.commands import common

    rebuild = __import__(f"mbptt_mjx.commands.{group}", fromlist=["rebuild"]).rebuild
    return common.load_checkpoint(str(run_dir), lambda m: rebuild(m, **changes))


def test_organism_train_json_is_the_metrics_and_the_validation_of_the_saved_parameters(tmp_path, capsys):
    """Catches a `--json` that prints something else than what was trained (a
    stale or partial metrics dict, the validation of other parameters, the
    first point instead of the last): stdout is one JSON object equal to
    metrics.json (less the config), and its final validation reward is the mean
    over the fixed validation set of the last checkpoint's parameters,
    recomputed here with a Python loop over env.step for a few episodes."""
    out = tmp_path / "run"
    code, stdout, err = run_cli(capsys, "organism", "train", *FAST, "--iterations", "20", "--seeds", "2",
                                "--lr", "0.01", "--out", out, "--json")
    assert code == 0, err
    printed = json.loads(stdout)
    metrics = json.loads((out / "metrics.json").read_text())
    assert printed == {k: v for k, v in metrics.items() if k != "config"}
    assert printed["curve"]["iteration"] == [10, 20]
    assert printed["per_seed_final_validation_reward"] == printed["curve"]["validation_reward"][-1]
    assert printed["final_validation_reward"] == pytest.approx(np.mean(printed["per_seed_final_validation_reward"]),
                                                               rel=1e-12)
    trainer, ts, meta = _trainer_and_state(out, "organism")
    assert meta["iteration"] == 20
    val = trainer.validation_states()
    n = int(jax.tree_util.tree_leaves(val)[0].shape[0])
    assert n == 32
    for k in range(2):
        params = jax.tree_util.tree_map(lambda x: x[k], ts.params)
        rets = []
        for i in range(n):
            s = jax.tree_util.tree_map(lambda x: x[i], val)
            total = 0.0
            for _ in range(trainer.horizon):
                s = trainer.env.step(s, trainer.policy(params, s.obs))
                total += float(s.reward)
            rets.append(total)
        assert printed["per_seed_final_validation_reward"][k] == pytest.approx(np.mean(rets), rel=1e-5)
    # both seeds trained: each beats its untrained actor (20 updates of 10-step episodes)
    before = trainer.validate(trainer.init([0, 1]).params)[0]
    assert np.all(np.asarray(printed["per_seed_final_validation_reward"]) > before + 0.3), before


def test_init_from_starts_every_seed_from_the_checkpoints_actor_on_another_horizon(tmp_path, capsys):
    """--init-from: a run on 30-step rides starts both its seeds from a 20-step run's actor. With a
    learning rate of 1e-12 nothing moves, so each seed's first validation is the source actor's
    return on the new run's validation rides, and both seeds are equal; the source is recorded; a
    different actor is refused, naming both."""
    src, new = tmp_path / "src", tmp_path / "new"
    common = ["bicycle", "train", "--body", "analytic", "--batch-size", "4", "--val-episodes", "4",
              "--eval-every", "1", "--no-progress"]
    code, _, err = run_cli(capsys, *common, "--iterations", "2", "--steps", "20", "--lr", "0.05", "--out", src)
    assert code == 0, err
    code, _, err = run_cli(capsys, *common, "--iterations", "1", "--steps", "30", "--optimizer", "sgd", "--lr",
                           "1e-12", "--seeds", "2", "--init-from", src, "--out", new)
    assert code == 0, err
    _, src_ts, _ = _trainer_and_state(src, "bicycle")
    trainer, ts, meta = _trainer_and_state(new, "bicycle")
    actor = jax.tree_util.tree_map(lambda x: x[0], src_ts.params)
    for k in range(2):
        np.testing.assert_allclose(np.asarray(jax.tree_util.tree_leaves(ts.params)[0][k]),
                                   np.asarray(jax.tree_util.tree_leaves(actor)[0]), atol=1e-9)
    stacked = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), actor)
    expected = np.asarray(trainer.evaluate(stacked, trainer.validation_states())[0])
    first = meta["history"]["validation_reward"][0]
    np.testing.assert_allclose(first, expected, rtol=1e-9, atol=1e-9)
    fresh = np.asarray(trainer.evaluate(trainer.init([0, 1]).params, trainer.validation_states())[0])
    assert not np.allclose(first, fresh, atol=1e-6)  # a run that ignored --init-from would score this
    assert meta["init_from"]["iteration"] == 2 and meta["init_from"]["config"]["task"]["horizon"] == 20
    code, _, err = run_cli(capsys, "organism", "train", *FAST, "--iterations", "1", "--init-from", src,
                           "--out", tmp_path / "org")
    assert code == 2 and "is a 'bicycle' run, not an organism run" in err
    code, _, err = run_cli(capsys, "organism", "train", *FAST, "--iterations", "1", "--out", tmp_path / "o6")
    assert code == 0, err
    code, _, err = run_cli(capsys, "organism", "train", *FAST, "--hidden", "8", "--iterations", "1",
                           "--init-from", tmp_path / "o6", "--out", tmp_path / "o8")
    assert code == 2 and "--init-from" in err and "'hidden': (6,)" in err and "'hidden': (8,)" in err, err


def test_bicycle_train_and_eval_json_values(tmp_path, capsys):
    """Catches a bicycle eval that summarises the wrong rides or fields (e.g.
    progress over the wrong distance, a fraction over seeds instead of rides):
    one ride of the trained actor, recomputed with a Python loop over env.step,
    gives the printed return, progress ratio and balance; train's stdout is its
    metrics.json."""
    out = tmp_path / "bike"
    code, stdout, err = run_cli(capsys, "bicycle", "train", "--body", "analytic", "--iterations", "2",
                                "--batch-size", "4", "--steps", "20", "--val-episodes", "4", "--eval-every", "1",
                                "--seeds", "1", "--out", out, "--no-progress", "--json", "--goal-angle", "45")
    assert code == 0, err
    printed = json.loads(stdout)
    metrics = json.loads((out / "metrics.json").read_text())
    assert printed["final_validation_reward"] == metrics["final_validation_reward"]
    assert printed["per_seed_final_validation_reward"] == metrics["curve"]["validation_reward"][-1]
    code, stdout, err = run_cli(capsys, "bicycle", "eval", out, "--episodes", "1", "--seed", "5", "--steps", "60",
                                "--json")
    assert code == 0, err
    res = json.loads(stdout)
    trainer, ts, _ = _trainer_and_state(out, "bicycle", horizon=60)
    env = trainer.env
    params = jax.tree_util.tree_map(lambda x: x[0], ts.params)
    key = jax.random.split(jax.random.key(5), 1)[0]
    s = env.reset(key)
    d0 = float(jnp.linalg.norm(s.task.goal - env.body.bike(s.body).front))
    total, balanced = 0.0, True
    for _ in range(60):
        s = env.step(s, trainer.policy(params, s.obs))
        total += float(s.reward)
        balanced &= abs(float(env.body.bike(s.body).omega)) <= np.pi / 15
    d_end = float(jnp.linalg.norm(s.task.goal - env.body.bike(s.body).front))
    ratio = min((d0 - d_end) / (env.params.v * 60 * env.params.dt), 1.0)
    assert res["episodes"] == 1 and res["steps"] == 60
    assert res["mean_return"] == pytest.approx(total, rel=1e-6, abs=1e-9)
    assert res["mean_progress_ratio"] == pytest.approx(ratio, rel=1e-6, abs=1e-9)
    assert res["balanced_fraction"] == float(balanced)
    assert res["mean_survival"] == 60.0
    assert res["per_seed"][0]["mean_return"] == res["mean_return"]


def test_ctrl_c_exits_130_and_keeps_the_last_checkpoint(tmp_path, capsys, monkeypatch):
    """Catches a Ctrl-C that is swallowed (exit 0), reported as a failure other
    than 130, or that loses the checkpoint written before it: the interrupt
    comes while the second checkpoint is being written; the first one stays,
    and --resume finishes the run."""
    out = tmp_path / "run"
    real_save, calls = ckpt.save, []

    def save(*a, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_save(*a, **kw)

    monkeypatch.setattr(ckpt, "save", save)
    code, _, err = run_cli(capsys, "organism", "train", *FAST, "--iterations", "30", "--out", out)
    assert code == 130, err
    assert "mbptt: interrupted" in err and "--resume" in err
    assert [p.name for p in ckpt.list_checkpoints(out)] == ["ckpt_00000010.npz"]
    monkeypatch.setattr(ckpt, "save", real_save)
    code, _, err = run_cli(capsys, "organism", "train", *FAST, "--iterations", "30", "--out", out, "--resume")
    assert code == 0, err
    assert json.loads((out / "metrics.json").read_text())["curve"]["iteration"] == [10, 20, 30]


def test_nan_exits_2_with_one_line_and_keeps_the_last_good_checkpoint(tmp_path, capsys, monkeypatch):
    """Catches a NaN run that exits 0 or 1 (a traceback), or that writes the NaN
    parameters: a run trained for one chunk, resumed on an env whose rewards
    are NaN, exits 2 with one "mbptt: error:" line, and the good checkpoint
    stays the last one."""
    import mbptt_mjx.experiments.organism as organism
    from mbptt_mjx.env import replace

    out = tmp_path / "run"
    code, _, err = run_cli(capsys, "organism", "train", *FAST, "--iterations", "10", "--out", out)
    assert code == 0, err
    real_make_env = organism.make_env

    class Poisoned:
        def __init__(self, env):
            self._env = env

        def __getattr__(self, name):
            return getattr(self._env, name)

        def step(self, state, action):
            s = self._env.step(state, action)
            return replace(s, reward=s.reward * jnp.nan)

    monkeypatch.setattr(organism, "make_env", lambda exp: Poisoned(real_make_env(exp)))
    code, stdout, err = run_cli(capsys, "organism", "train", *FAST, "--iterations", "20", "--out", out,
                                "--resume", "--json")
    assert code == 2, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert lines[-1].startswith("mbptt: error: parameters became NaN/inf between iterations 10 and 20")
    assert "Traceback" not in err and stdout == ""
    assert [p.name for p in ckpt.list_checkpoints(out)] == ["ckpt_00000010.npz"]


def test_unwritable_output_folder_is_refused_also_as_root(tmp_path, capsys):
    """Catches a missing writability check (the run would crash later, or write
    nowhere): a folder that cannot be created is refused with exit 2 and a
    clear message. As root (CI), a read-only file system stands in for a
    read-only folder: /sys refuses new entries even to root."""
    targets = []
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        targets.append(ro / "run")
    sys_dir = Path("/sys/mbptt_mjx_test_run")
    if Path("/sys").is_dir():
        try:
            sys_dir.mkdir()
        except OSError:
            targets.append(sys_dir)
        else:  # a writable /sys (unusual): nothing to test there
            sys_dir.rmdir()
    if not targets:
        pytest.skip("no read-only location on this machine")
    for target in targets:
        code, _, err = run_cli(capsys, "organism", "train", *FAST, "--iterations", "10", "--out", target)
        assert code == 2 and "not writable" in err, (target, err)


def test_the_sweep_scripts_fresh_scores_are_the_final_parameters_on_a_drawn_set(tmp_path, capsys):
    """scripts/sweep_organism.py --fresh N --fresh-seed S,T scores each seed's final parameters on N
    episodes drawn from S and from T: with the validation set's own seed and size it must repeat the final
    validation reward seed for seed (catches the initial or another seed's parameters scored, or
    another sample drawn); a bad --fresh is refused naming it."""
    script = load_script("sweep_organism")
    val_seed, n = TrainConfig().val_seed, 16
    entry = {"name": "tiny", "seeds": [0, 1], "org": {"memory_nodes": 2},
             "train": {"iterations": 4, "eval_every": 2, "batch_size": 8, "val_episodes": n, "monitor_episodes": 8,
                       "rollback": None}}
    (tmp_path / "spec.json").write_text(json.dumps([entry]))
    out = tmp_path / "out.json"
    other = val_seed + 1
    assert script.main([str(tmp_path / "spec.json"), "--fresh", str(n), "--fresh-seed", f"{val_seed},{other}",
                        "--out", str(out)]) == 0
    (r,) = json.loads(out.read_text())
    fresh = r[f"fresh_eval_{n}_seed{val_seed}"]
    assert fresh["episodes"] == n and len(fresh["per_seed"]) == 2
    assert fresh["per_seed"] == pytest.approx(r["final"], rel=1e-5)
    assert r["command"].endswith(f"--fresh-seed {val_seed},{other} --out {out}") and r["device"]
    # the second sample scores the same parameters on other episodes: its own numbers, not a copy
    assert r[f"fresh_eval_{n}_seed{other}"]["per_seed"] != pytest.approx(r["final"], rel=1e-5)
    assert r["validation_reward"][0] != r["final"]  # it trained: the first and last validations differ
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        script.main([str(tmp_path / "spec.json"), "--fresh", "-3"])
    assert e.value.code == 2 and "argument --fresh: expected an integer >= 0, got -3" in capsys.readouterr().err


def test_the_sweep_scripts_stop_at_records_each_seeds_first_iteration_there_and_stops_when_all_got_there(
        tmp_path, capsys):
    """scripts/sweep_organism.py --stop-at R: each seed's first validation at or above R (None: never),
    seed by seed, and the entry stops once every seed has been there (a target every seed meets at
    once stops after the first chunk of a longer schedule)."""
    script = load_script("sweep_organism")
    # seed 0 first reaches 3 at iteration 4, seed 1 at 2 (and falls back later): first times, not the last
    assert script.first_reached([2, 4, 6], [[1.0, 5.0], [3.0, 6.0], [7.0, 2.0]], 3.0) == [4, 2]
    assert script.first_reached([2, 4, 6], [[1.0, 5.0], [3.0, 6.0], [7.0, 2.0]], 6.5) == [6, None]
    entry = {"name": "tiny", "seeds": [0, 1], "org": {"memory_nodes": 2},
             "train": {"iterations": 8, "eval_every": 2, "batch_size": 8, "val_episodes": 16, "monitor_episodes": 8,
                       "rollback": None}}
    (tmp_path / "spec.json").write_text(json.dumps([entry]))
    out = tmp_path / "out.json"
    assert script.main([str(tmp_path / "spec.json"), "--stop-at=-1e9", "--out", str(out)]) == 0
    (r,) = json.loads(out.read_text())
    assert r["iteration"] == [2] and r["first_reached"] == {"value": -1e9, "iterations": [2, 2]}
    assert r["train_config"]["iterations"] == 8 and "first -1000000000.0 at [2, 2]" in capsys.readouterr().out


def test_the_baselines_script_gives_every_agent_of_an_env_one_budget_and_filters_agents(tmp_path, capsys, monkeypatch):
    """scripts/reproduce_baselines.py: every run of one env has the same budget (environment steps
    and seeds: issue 15's rule); --algos runs only the agents it names and refuses an unknown one
    naming it; a result file of another budget (more seeds) is not taken as done; the learning-rate
    sweep differs from the main runs in the rate alone."""
    script = load_script("reproduce_baselines")
    for env in ("maze", "organism"):
        budgets = {(c.timesteps, c.seeds) for c in script.RUNS if c.env == env}
        assert len(budgets) == 1, (env, budgets)
    # an unfinished run keeps its checkpoint outside assets/, one file per seed range
    import dataclasses

    long = script.LONG_RUNS[0]
    ckpt = script.checkpoint_path(long, script.result_path(long, script.LONG))
    later = dataclasses.replace(long, first_seed=1, seeds=2)
    assert ckpt.parent == script.CHECKPOINTS / "long" and script.CHECKPOINTS.relative_to(script.ROOT).parts[0] == "runs"
    assert ckpt != script.checkpoint_path(later, script.result_path(long, script.LONG))
    monkeypatch.setattr(script, "OUT", tmp_path / "results")  # none done yet: the dry run lists them all
    assert script.main(["--only", "organism", "--algos", "sac,ppo", "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert sorted(lines) == sorted(f"would run organism-{t}-analytic-{m}-{a} (90,000 steps x 3 seeds)"
                                   for t, m in (("fixed", "none"), ("poe", "mgu")) for a in ("sac", "ppo"))
    with pytest.raises(SystemExit) as e:
        script.main(["--algos", "sac,foo", "--dry-run"])
    assert e.value.code == 2 and "unknown agent(s) foo" in capsys.readouterr().err
    cfg = next(c for c in script.RUNS if c.env == "organism")
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"config": {"timesteps": cfg.timesteps, "seeds": cfg.seeds - 1}}))
    assert not script.is_done(cfg, path)
    path.write_text(json.dumps({"config": {"timesteps": cfg.timesteps, "seeds": cfg.seeds}}))
    assert script.is_done(cfg, path)
    # the same budget and seed count from another first seed is another run, not this one done
    path.write_text(json.dumps({"config": {"timesteps": cfg.timesteps, "seeds": cfg.seeds, "first_seed": 5}}))
    assert not script.is_done(cfg, path) and script.seeds_to_add(cfg, path) == 0
    path.write_text(json.dumps({"config": {"timesteps": cfg.timesteps, "seeds": cfg.seeds, "first_seed": 0}}))
    assert script.is_done(cfg, path)
    # a result of the same run with fewer seeds: only the missing seeds are trained, then merged
    assert script.seeds_to_add(cfg, path) == 0
    path.write_text(json.dumps({"config": {"timesteps": cfg.timesteps, "seeds": cfg.seeds - 1}}))
    assert script.seeds_to_add(cfg, path) == cfg.seeds - 1
    path.write_text(json.dumps({"config": {"timesteps": cfg.timesteps + 1, "seeds": 1}}))  # another budget
    assert script.seeds_to_add(cfg, path) == 0
    maze = next(c for c in script.RUNS if c.env == "maze")
    (tmp_path / "results").mkdir(exist_ok=True)
    script.result_path(maze).write_text(json.dumps({"config": {"timesteps": maze.timesteps, "seeds": 2}}))
    assert script.main(["--only", "maze", "--algos", maze.algo, "--dry-run"]) == 0
    assert (f"would run {maze.label()} ({maze.timesteps:,} steps x {maze.seeds} seeds; seeds 2-{maze.seeds - 1} "
            f"added to the 2 done)") in capsys.readouterr().out.splitlines()
    # the learning-rate sweep: each run is a POE run of the main table but for its rate (and seed 0 alone),
    # in a folder of its rate, and a result of another rate is not taken as done
    main_poe = {c.algo: c for c in script.RUNS if c.env == "organism" and c.task == "poe"}
    assert {c.lr for c in script.LR_RUNS} == set(script.LR_RATES) and None not in script.LR_RATES
    for c in script.LR_RUNS:
        assert dataclasses.replace(c, lr=None, seeds=main_poe[c.algo].seeds) == main_poe[c.algo]
        assert script.result_path(c, script.lr_folder(c.lr)).parent.name == f"lr_{c.lr:g}"
    lr_cfg = script.LR_RUNS[0]
    path.write_text(json.dumps({"config": {"timesteps": lr_cfg.timesteps, "seeds": 1, "lr": 1e-3}}))
    assert not script.is_done(lr_cfg, path)
    path.write_text(json.dumps({"config": {"timesteps": lr_cfg.timesteps, "seeds": 1, "lr": lr_cfg.lr}}))
    assert script.is_done(lr_cfg, path)
    # our BPTT beside them is rerun when the organism's defaults moved (the batch, the optimizer), not otherwise
    tc, now = script.bptt_train_config("poe"), script.bptt_settings("poe")
    assert now == {"iterations": tc.iterations, "eval_every": tc.eval_every, "batch_size": tc.batch_size,
                   "lr": tc.lr, "optimizer": tc.optimizer}
    assert not script.bptt_is_stale(now, "poe")
    assert script.bptt_is_stale({**now, "batch_size": tc.batch_size + 100}, "poe")
    assert script.bptt_is_stale({k: v for k, v in now.items() if k != "optimizer"}, "poe")  # Adam's, then


def test_the_baselines_script_trains_the_long_budgets_seed_by_seed(tmp_path, monkeypatch):
    """With seed_by_seed (the long budgets), each seed is trained alone and merged into the result file
    as it finishes, so a stopped session keeps every finished seed; a file that already holds seeds is
    continued from the next one, and the merged file has every seed's score in order."""
    import dataclasses

    from mbptt_mjx.baselines import sb3

    script = load_script("reproduce_baselines")
    calls = []

    def fake_run(cfg, checkpoint=None, resume=False):  # a result of `cfg`'s seeds, scored 10 + seed
        calls.append((cfg.first_seed, cfg.seeds, resume, checkpoint))
        seeds = range(cfg.first_seed, cfg.first_seed + cfg.seeds)
        return {"config": dataclasses.asdict(cfg), "machine": "test", "versions": {},
                "final": {"mean": 0.0, "stderr": 0.0, "per_seed": [10.0 + s for s in seeds],
                          "details": [{} for _ in seeds], "seeds": list(seeds)},
                "curve": {"env_steps": [1, 2], "mean": [0.0, 0.0], "per_seed": [[s, s] for s in seeds],
                          "wall_s": [[0.0, 1.0] for _ in seeds]},
                "train_time_s": [1.0 for _ in seeds]}

    monkeypatch.setattr(sb3, "run_baseline", fake_run)
    monkeypatch.setattr(script, "CHECKPOINTS", tmp_path / "runs")
    monkeypatch.setattr(script, "OUT", tmp_path)
    cfg = dataclasses.replace(script.LONG_RUNS[0], seeds=3)
    script.run_baselines(None, False, [cfg], tmp_path / "long", seed_by_seed=True)
    assert [(c[0], c[1], c[2]) for c in calls] == [(0, 1, True), (1, 1, True), (2, 1, True)]
    assert len({c[3] for c in calls}) == 3  # a checkpoint file per seed
    r = json.loads(script.result_path(cfg, tmp_path / "long").read_text())
    assert r["config"]["seeds"] == 3 and r["final"]["per_seed"] == [10.0, 11.0, 12.0]
    assert [p["first_seed"] for p in r["merged_from"]] == [0, 1, 2]
    assert script.is_done(cfg, script.result_path(cfg, tmp_path / "long"))
    # a file with seeds 0-1 (a session stopped after them): only seed 2 is trained, then merged
    two = sb3.merge_results([fake_run(dataclasses.replace(cfg, seeds=1)),
                             fake_run(dataclasses.replace(cfg, first_seed=1, seeds=1))])
    calls.clear()
    path = script.result_path(cfg, tmp_path / "long")
    path.write_text(json.dumps(two))
    script.run_baselines(None, False, [cfg], tmp_path / "long", seed_by_seed=True)
    assert [(c[0], c[1]) for c in calls] == [(2, 1)]
    assert json.loads(path.read_text())["final"]["per_seed"] == [10.0, 11.0, 12.0]
    # without it the missing seeds run as one range
    path.write_text(json.dumps(fake_run(dataclasses.replace(cfg, seeds=1))))
    calls.clear()
    script.run_baselines(None, False, [cfg], tmp_path / "long")
    assert [(c[0], c[1]) for c in calls] == [(1, 2)]
