"""`mbptt baselines run` and mbptt_mjx.baselines.sb3 on tiny budgets (issue 15): every agent trains,
is scored by our evaluations, and gives finite numbers in the result schema; bad names and
budgets fail with a clear message (those run without the extra).

The training tests skip when stable-baselines3 or torch is missing (the test extra has
gymnasium only: docs/testing.md).
"""

import json
import math

import pytest

from mbptt_mjx.baselines.config import ALGOS, CELL_NAMES, BaselineConfig
from mbptt_mjx.cli import main


def test_the_config_knows_the_memory_cells():
    from mbptt_mjx.memory import CELLS

    assert CELL_NAMES == tuple(CELLS)


@pytest.mark.parametrize("argv, match", [
    (["--env", "maze", "--algo", "sac"], "algorithm 'sac' does not run on the maze (its actions are discrete); "
                                         "choose one of ppo, a2c, dqn"),
    (["--env", "organism", "--algo", "dqn"], "algorithm 'dqn' does not run on the organism"),
    (["--env", "maze", "--algo", "ppo", "--memory", "mgu"], "unknown memory 'mgu' for the maze; choose one of "
                                                            "table, none"),
    (["--env", "organism", "--algo", "sac", "--memory", "table"], "unknown memory 'table' for the organism"),
])
def test_bad_combinations_fail_with_one_clear_line(argv, match, capsys):
    assert main(["baselines", "run", *argv]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1


@pytest.mark.parametrize("argv, match", [
    (["--env", "bicycle", "--algo", "ppo"], "invalid choice: 'bicycle'"),
    (["--env", "maze", "--algo", "trpo"], "invalid choice: 'trpo'"),
    (["--env", "maze", "--algo", "ppo", "--timesteps", "0"], "--timesteps: expected a positive integer, got 0"),
    (["--env", "maze", "--algo", "ppo", "--timesteps", "1e5"], "--timesteps: expected a positive integer, got '1e5'"),
    (["--env", "maze", "--algo", "ppo", "--seeds", "-1"], "--seeds: expected a positive integer, got -1"),
])
def test_bad_names_and_budgets_are_refused_by_the_parser(argv, match, capsys):
    with pytest.raises(SystemExit) as e:
        main(["baselines", "run", *argv])
    assert e.value.code == 2 and match in capsys.readouterr().err


def test_config_errors_name_the_value():
    with pytest.raises(ValueError, match="timesteps must be a positive integer, got 0"):
        BaselineConfig(timesteps=0)
    with pytest.raises(ValueError, match="unknown env 'cartpole'; choose one of maze, organism"):
        BaselineConfig(env="cartpole")


# ---- training (needs the extra) -----------------------------------------------------------
def check_schema(r: dict, cfg: BaselineConfig) -> None:
    assert r["schema"] == "mbptt-baselines/1" and r["label"] == cfg.label()
    f, c = r["final"], r["curve"]
    assert len(f["per_seed"]) == cfg.seeds and all(math.isfinite(v) for v in f["per_seed"])
    assert math.isfinite(f["mean"]) and math.isfinite(f["stderr"]) and f["stderr"] >= 0
    n = len(c["env_steps"])
    assert n >= 2 and c["env_steps"][0] == 0 and c["env_steps"][-1] >= cfg.timesteps
    assert c["env_steps"] == sorted(c["env_steps"]) and len(c["mean"]) == n
    assert len(c["per_seed"]) == len(c["wall_s"]) == cfg.seeds
    assert all(len(w) == n and w == sorted(w) for w in c["wall_s"]) and c["mean"][-1] == pytest.approx(f["mean"])
    assert len(r["train_time_s"]) == cfg.seeds and r["versions"]["stable_baselines3"]
    json.dumps(r, allow_nan=False)


@pytest.fixture(scope="module")
def sb3():
    pytest.importorskip("torch")
    return pytest.importorskip("stable_baselines3")


@pytest.mark.parametrize("algo", ALGOS["maze"])
def test_maze_agents_train_and_are_scored_by_the_tour(sb3, algo):
    from mbptt_mjx.baselines.sb3 import run_baseline
    from mbptt_mjx.maze.tour import optimal_tour
    from mbptt_mjx.maze.mazes import MAZES

    cfg = BaselineConfig(env="maze", algo=algo, maze="small_corridor", timesteps=300, seeds=2, eval_every=150)
    r = run_baseline(cfg, progress=False)
    check_schema(r, cfg)
    assert r["metric"]["never"] == 1000 and r["hyperparameters"]["net_arch"] == [64, 64]
    for total, detail in zip(r["final"]["per_seed"], r["final"]["details"]):
        assert optimal_tour(MAZES["small_corridor"]) <= total <= 1000 and sum(detail["steps_per_exit"]) == total


@pytest.mark.parametrize("algo", ALGOS["organism"])
def test_organism_agents_train_and_are_scored_on_the_validation_set(sb3, algo):
    from mbptt_mjx.baselines.sb3 import run_baseline

    cfg = BaselineConfig(env="organism", algo=algo, task="poe", memory="mgu", memory_nodes=4, timesteps=120,
                         update_every=60, eval_every=60, val_episodes=100)
    r = run_baseline(cfg, progress=False)
    check_schema(r, cfg)
    assert -30 < r["final"]["mean"] < 30 and r["hyperparameters"]["net_arch"] == [20]


def test_cli_writes_the_result_file_and_prints_the_same_json(sb3, tmp_path, capsys):
    out = tmp_path / "res"
    rc = main(["baselines", "run", "--env", "maze", "--algo", "dqn", "--maze", "small_corridor", "--memory", "none",
               "--timesteps", "200", "--seeds", "1", "--out", str(out), "--json", "--no-progress"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((out / "maze-small_corridor-none-dqn.json").read_text())
    assert printed == written and written["config"]["memory"] == "none"
    assert not list(out.glob("*.checkpoint.pkl"))  # the result is written: the run's checkpoint is gone
    check_schema(written, BaselineConfig(env="maze", algo="dqn", maze="small_corridor", memory="none",
                                         timesteps=200))


def _result(first_seed: int, finals: list[float], steps=(0, 5, 10), **config) -> dict:
    """A run_baseline-shaped result of seeds first_seed.. with the given final scores."""
    n = len(finals)
    return {"schema": "mbptt-baselines/1", "label": "maze-cross-table-ppo",
            "config": {"algo": "ppo", "timesteps": 10, "seeds": n, "first_seed": first_seed, **config},
            "hyperparameters": {"n_steps": 8},
            "final": {"mean": sum(finals) / n, "stderr": 0.0, "per_seed": finals, "details": [{"k": f} for f in finals],
                      "seeds": list(range(first_seed, first_seed + n))},
            "curve": {"env_steps": list(steps), "mean": [], "per_seed": [[f + 2, f + 1, f] for f in finals],
                      "wall_s": [[0.0, 1.0, 2.0] for _ in finals]},
            "train_time_s": [2.0] * n, "machine": {"cpu": f"m{first_seed}"}, "versions": {}, "elapsed_s": 3.0 * n}


def test_merged_seed_ranges_score_like_one_run_over_all_seeds_and_refuse_what_is_not_one_run():
    from mbptt_mjx.baselines.sb3 import _stderr, merge_results

    a, b = _result(0, [10.0, 20.0]), _result(2, [60.0])
    del a["config"]["first_seed"]  # results written before first_seed existed start at seed 0
    m = merge_results([a, b])
    assert m["config"]["seeds"] == 3 and m["config"]["first_seed"] == 0
    assert m["final"]["per_seed"] == [10.0, 20.0, 60.0] and m["final"]["seeds"] == [0, 1, 2]
    assert m["final"]["mean"] == pytest.approx(30.0) and m["final"]["stderr"] == pytest.approx(_stderr([10, 20, 60]))
    assert m["final"]["details"] == [{"k": 10.0}, {"k": 20.0}, {"k": 60.0}]
    assert m["curve"]["mean"] == pytest.approx([32.0, 31.0, 30.0]) and len(m["curve"]["wall_s"]) == 3
    assert m["train_time_s"] == [2.0, 2.0, 2.0]
    assert [(p["first_seed"], p["seeds"], p["machine"]["cpu"]) for p in m["merged_from"]] == [(0, 2, "m0"), (2, 1, "m2")]
    assert "elapsed_s" not in m  # the caller sums the parts' own
    b["resumed"] = [{"seed": 2, "at_step": 5}]  # a range resumed from its checkpoint keeps saying so
    m = merge_results([a, b])
    assert "resumed" not in m and [p.get("resumed") for p in m["merged_from"]] == [None, b["resumed"]]
    # a merged result merges again, keeping where each range ran
    assert [p["first_seed"] for p in merge_results([m, _result(3, [0.0])])["merged_from"]] == [0, 2, 3]
    with pytest.raises(ValueError, match=r"different runs: \['timesteps'\] differ"):
        merge_results([_result(0, [1.0]), _result(1, [2.0], timesteps=20)])
    with pytest.raises(ValueError, match="expected first seed 1, got 2"):
        merge_results([_result(0, [1.0]), _result(2, [2.0])])
    with pytest.raises(ValueError, match="different environment steps"):
        merge_results([_result(0, [1.0]), _result(1, [2.0], steps=(0, 4, 10))])


# ---- checkpoints: a run stopped mid-way and resumed scores as one that never stopped ----------
RESUMABLE = {  # (config, the evaluation a Ctrl-C stops it at)
    # off-policy on the organism: replay buffer, Gaussian action noise, torch's target-policy noise
    "td3": (dict(env="organism", algo="td3", task="poe", memory="mgu", memory_nodes=4, timesteps=600,
                 update_every=60, eval_every=150, val_episodes=50), 3),
    # a stochastic policy (torch's generator) and the entropy coefficient's own optimiser
    "sac": (dict(env="organism", algo="sac", task="fixed", memory="none", timesteps=360, update_every=60,
                 eval_every=120, val_episodes=50), 3),
    # on-policy on the maze, two seeds: stopped in the second seed, the first one done
    "a2c": (dict(env="maze", algo="a2c", maze="small_corridor", timesteps=300, eval_every=100, seeds=2), 6),
    # discrete random actions before learning starts (the action space's generator), exploration schedule
    "dqn": (dict(env="maze", algo="dqn", maze="small_corridor", timesteps=400, eval_every=100), 3),
}


def _stopping_evaluator(monkeypatch, stop_at: int) -> list[int]:
    """make_evaluator's evaluations, with a Ctrl-C raised at the `stop_at`-th one (counted across runs)."""
    import mbptt_mjx.baselines.sb3 as sb3mod

    real, calls = sb3mod.make_evaluator, []

    def make(cfg):
        evaluate, metric = real(cfg)

        def stopping(model):
            calls.append(int(model.num_timesteps))
            if len(calls) == stop_at:
                raise KeyboardInterrupt
            return evaluate(model)

        return stopping, metric

    monkeypatch.setattr(sb3mod, "make_evaluator", make)
    return calls


@pytest.mark.parametrize("algo", sorted(RESUMABLE))
def test_a_run_stopped_and_resumed_from_its_checkpoint_equals_one_that_never_stopped(sb3, algo, tmp_path,
                                                                                    monkeypatch):
    from mbptt_mjx.baselines.sb3 import run_baseline

    kwargs, stop_at = RESUMABLE[algo]
    cfg = BaselineConfig(**kwargs)
    whole = run_baseline(cfg, progress=False)
    ckpt = tmp_path / "run.ckpt"
    calls = _stopping_evaluator(monkeypatch, stop_at)
    with pytest.raises(KeyboardInterrupt):
        run_baseline(cfg, progress=False, checkpoint=ckpt)
    assert ckpt.exists() and not list(tmp_path.glob(".*.tmp"))  # the last good checkpoint, nothing half-written
    with pytest.raises(ValueError, match="holds the checkpoint of an unfinished run; resume it"):
        run_baseline(cfg, progress=False, checkpoint=ckpt)  # refused without resume: nothing overwritten
    resumed = run_baseline(cfg, progress=False, checkpoint=ckpt, resume=True)
    assert resumed["final"]["per_seed"] == whole["final"]["per_seed"]  # to the last bit
    assert resumed["curve"]["per_seed"] == whole["curve"]["per_seed"]
    assert resumed["curve"]["env_steps"] == whole["curve"]["env_steps"]
    (at,) = resumed["resumed"]
    assert at["seed"] == cfg.first_seed + cfg.seeds - 1 and 0 < at["at_step"] < calls[-1] and "resumed" not in whole
    check_schema(resumed, cfg)


def test_a_checkpoint_of_another_run_or_no_checkpoint_at_all_is_refused_naming_it(sb3, tmp_path):
    from mbptt_mjx.baselines.sb3 import read_checkpoint

    bad = tmp_path / "junk.ckpt"
    bad.write_bytes(b"not a pickle")
    cfg = BaselineConfig(**RESUMABLE["a2c"][0])
    with pytest.raises(ValueError, match="is not a readable baselines checkpoint"):
        read_checkpoint(bad, cfg)
    import pickle

    from mbptt_mjx.baselines.sb3 import CHECKPOINT_SCHEMA
    import dataclasses

    other = tmp_path / "other.ckpt"
    other.write_bytes(pickle.dumps({"schema": CHECKPOINT_SCHEMA, "config": dataclasses.asdict(
        dataclasses.replace(cfg, timesteps=999)), "finished": [], "current": None, "resumed": []}))
    with pytest.raises(ValueError, match=r"is a checkpoint of another run \(config\): timesteps 999 there, 300 here"):
        read_checkpoint(other, cfg)


def test_the_cli_keeps_an_unfinished_run_and_resumes_it_only_when_asked(sb3, tmp_path, capsys):
    argv = ["baselines", "run", "--env", "maze", "--algo", "a2c", "--maze", "small_corridor", "--timesteps", "300",
            "--no-progress"]
    assert main([*argv, "--resume"]) == 2
    assert "--resume continues the run kept in an --out folder; give --out DIR" in capsys.readouterr().err
    out = tmp_path / "res"
    out.mkdir()
    kept = out / "maze-small_corridor-table-a2c.checkpoint.pkl"
    kept.write_bytes(b"an unfinished run")
    assert main([*argv, "--out", str(out)]) == 2
    assert "holds an unfinished run of maze-small_corridor-table-a2c; pass --resume" in capsys.readouterr().err
    assert kept.read_bytes() == b"an unfinished run"  # nothing overwritten
    assert main([*argv, "--out", str(out), "--resume"]) == 2
    assert "is not a readable baselines checkpoint" in capsys.readouterr().err
