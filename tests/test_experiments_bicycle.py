"""Bicycle BPTT learns: a short, fast run from the thesis's randomised start."""

import dataclasses

import numpy as np

from mbptt_mjx.experiments.bicycle import BicycleConfig, default_train_config, evaluate, make_env, summarise
from mbptt_mjx.learn.fit import fit
from mbptt_mjx.learn.train import make_train
from mbptt_mjx.tasks.bicycle import BicycleTaskConfig
from script_loader import load_script


def test_short_bicycle_training_learns_to_stay_up_longer():
    """Catches a bicycle pipeline through which nothing is learned (a gradient
    that does not reach the actor, e.g. a stop_gradient in the body, an action
    scaling of zero, a sign flip of the loss): from the randomised start
    (roll and handlebar ~ N(0, 1 deg)) an untrained rider falls (past pi/15)
    within 1.2 s on most of 32 fixed rides; after 60 updates of 1.2 s rides it
    balances on at least 90% of them, and its validation return rises."""
    task = BicycleTaskConfig(horizon=120, randomise_start=True, goal_angle=0.0)
    exp = BicycleConfig(task=task)
    tc = dataclasses.replace(default_train_config(exp), iterations=60, batch_size=16, eval_every=30,
                             val_episodes=32)
    tr = make_train(make_env(exp), exp.actor, tc)
    params0 = tr.init([0]).params
    ret0, surv0 = tr.validate(params0)
    ts, hist = fit(tr, [0], progress=False)
    ret1 = np.asarray(hist.validation_reward[-1])
    import jax

    keys = jax.random.split(jax.random.key(3), 32)
    before = summarise(jax.tree_util.tree_map(np.asarray, evaluate(tr.env, tr.policy, jax.tree_util.tree_map(
        lambda x: x[0], params0), keys)))
    after = summarise(jax.tree_util.tree_map(np.asarray, evaluate(tr.env, tr.policy, jax.tree_util.tree_map(
        lambda x: x[0], ts.params), keys)))
    assert before["balanced_fraction"] < 0.5 and after["balanced_fraction"] >= 0.9, (before, after)
    assert after["mean_upright_steps"] > before["mean_upright_steps"] + 5, (before, after)
    assert float(ret1[0]) > float(ret0[0]) + 0.2, (ret0, ret1)


GOAL90 = __import__("pathlib").Path(__file__).resolve().parents[1] / "assets" / "bicycle" / "goal90"


def test_chunked_evaluation_rides_the_same_rides(monkeypatch):
    """Where a body limits the rides per compiled call (an MJX body on the CPU), `eval` rides each seed's
    rides in equal chunks (the last padded): the outcomes equal the one-call evaluation's, ride for ride.
    Catches a chunk that redraws or drops rides, a pad counted as rides, and seeds mixed up."""
    from mbptt_mjx.commands import bicycle as cmd
    from mbptt_mjx.commands.common import load_checkpoint

    train, ts, _ = load_checkpoint(str(GOAL90), cmd.rebuild)
    whole = cmd.evaluate_checkpoint(train, ts, 7, 5, steps=40)
    monkeypatch.setattr("mbptt_mjx.experiments.bicycle.max_rides", lambda body: 6)  # 3 rides per seed per call: chunks of 3, 3 and 1 + 2 padded
    chunked = cmd.evaluate_checkpoint(train, ts, 7, 5, steps=40)
    assert chunked == whole and chunked["episodes"] == 7 and len(chunked["per_seed"]) == 2
    assert chunked["per_seed"][0] != chunked["per_seed"][1]  # two different controllers


def test_the_mjx_bodies_refuse_cpu_batches_that_would_hang(capsys):
    """On the CPU an MJX bicycle takes at most 512 rides per compiled call (XLA's CPU runtime never returns
    from larger ones): `train` refuses seeds x batch above it with a clear error, before compiling anything;
    the analytic body has no limit."""
    import jax

    from mbptt_mjx.bodies.bicycle_mjx import MAX_CPU_RIDES
    from mbptt_mjx.cli import main
    from mbptt_mjx.experiments.bicycle import check_rides, max_rides

    assert jax.default_backend() == "cpu" and MAX_CPU_RIDES == 512
    mjx_body = make_env(BicycleConfig(body="mjx-randlov")).body
    assert max_rides(mjx_body) == 512 and max_rides(make_env(BicycleConfig()).body) is None
    check_rides(mjx_body, 512, "x")  # at the limit: fine
    assert main(["bicycle", "train", "--body", "mjx-randlov", "--seeds", "6", "--batch-size", "100",
                 "--iterations", "1", "--no-progress"]) == 2
    err = capsys.readouterr()[1]
    assert "--batch-size 100 x 6 seeds steps 600 rides at once" in err and "at most 512" in err and "GPU" in err


def test_a_linear_controller_rides_in_the_thesis_actor_and_starts_a_run(tmp_path, capsys):
    """linear_controller_params holds the gains in the output layer's shortcut rows (the actor's
    torque is tanh of the linear controller, up to the near-silent hidden layers; the lean output
    stays near 0); the script's run folder is a start that `train --init-from` takes, every seed
    starting exactly from those parameters."""
    import json

    import jax
    import jax.numpy as jnp
    import pytest

    from mbptt_mjx import checkpoint as ckpt
    from mbptt_mjx.cli import main
    from mbptt_mjx.experiments.bicycle import linear_controller_params, linear_gains
    from mbptt_mjx.policy import ActorConfig, apply_actor

    exp = BicycleConfig()
    env = make_env(exp)
    gains = linear_gains(2.0, 2.5, 0.3, 0.3)
    np.testing.assert_allclose(gains, [0.25, 0.3, -np.pi / 4, -0.15], rtol=1e-12)
    params = linear_controller_params(exp, env, gains)
    for obs in (jnp.array([0.3, -0.2, 0.1, 0.05, 0.7, 0.7]), jnp.array([-0.5, 0.4, -0.3, 0.2, -1.0, 0.0])):
        torque, lean = np.asarray(apply_actor(exp.actor, params, obs))
        assert torque == pytest.approx(np.tanh(np.dot(gains, np.asarray(obs[:4]))), abs=2e-3)
        assert abs(lean) < 2e-3
    with pytest.raises(ValueError, match="shortcut connections"):
        linear_controller_params(BicycleConfig(actor=ActorConfig(hidden=(4,))), env, gains)
    with pytest.raises(ValueError, match="7 gains for 6 observations"):
        linear_controller_params(exp, env, gains + [0.0, 0.0, 0.0])

    script = load_script("bicycle_linear_controllers")
    start = tmp_path / "lin"
    script.write_checkpoint(str(start), "analytic", [2.0, 2.5, 0.3, 0.3])
    with pytest.raises(FileExistsError, match="not empty"):
        script.write_checkpoint(str(start), "analytic", [2.0, 2.5, 0.3, 0.3])
    assert ckpt.load_meta(ckpt.resolve(start))["linear_controller"] == {"kp": 2.0, "a": 2.5, "b": 0.3, "kd": 0.3}
    goal_start = tmp_path / "goal"
    script.write_checkpoint(str(goal_start), "analytic", [10.0, 2.5, 1.0, 1.0, 0.02], goal_distance=54.0)
    meta = ckpt.load_meta(ckpt.resolve(goal_start))
    assert meta["linear_controller"] == {"kp": 10.0, "a": 2.5, "b": 1.0, "kd": 1.0, "goal_lean": 0.02}
    assert meta["config"]["task"]["goal_distance"] == 54.0
    out = tmp_path / "run"
    rc = main(["bicycle", "train", "--init-from", str(start), "--iterations", "1", "--batch-size", "2", "--steps",
               "5", "--val-episodes", "2", "--eval-every", "1", "--seeds", "2", "--lr", "1e-12", "--out", str(out),
               "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    assert "differs from the checkpoint's in task.horizon 1000 -> 5" in capsys.readouterr().err  # said, not refused
    trained = json.loads((out / "metrics.json").read_text())
    assert trained["init_from"]["checkpoint"].startswith(str(start))
    from mbptt_mjx.commands import bicycle as cmd
    from mbptt_mjx.commands.common import load_checkpoint

    _, ts, _ = load_checkpoint(str(out), cmd.rebuild)
    for seed in range(2):  # one update at lr 1e-12 leaves each seed where the linear start put it
        for a, b in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(ts.params)):
            np.testing.assert_allclose(np.asarray(b[seed]), np.asarray(a), atol=1e-9)


def test_a_goal_lean_steers_the_linear_controller_toward_the_goal():
    """linear_gains' goal lean g (omega_ref = -g sin(psi_g)) is a fifth weight, on sin(psi_g), that the
    thesis actor carries like the other four; on the analytic body it turns the balancing controller
    toward the goal: every ride stays up and gets far closer than riding straight on (g = 0), while
    the opposite sign steers away (goals up to 90 degrees off, 30 m, 10 s)."""
    import jax
    import jax.numpy as jnp
    import pytest

    from mbptt_mjx.experiments.bicycle import linear_controller_params, linear_gains
    from mbptt_mjx.policy import apply_actor

    balance = linear_gains(10.0, 2.5, 1.0, 1.0)
    toward = linear_gains(10.0, 2.5, 1.0, 1.0, goal_lean=0.02)
    assert toward[:4] == balance and toward[4] == pytest.approx(10.0 * 2.5 * 0.02 / 2)
    exp = BicycleConfig()
    env = make_env(exp)
    keys = jax.random.split(jax.random.key(20231), 32)
    ride = jax.jit(lambda p: evaluate(env, lambda q, o: apply_actor(exp.actor, q, o), p, keys))
    obs = jnp.array([0.1, -0.2, 0.05, 0.1, 0.8, 0.6])
    torque = apply_actor(exp.actor, linear_controller_params(exp, env, toward), obs)[0]
    assert float(torque) == pytest.approx(np.tanh(np.dot(toward, np.asarray(obs[:5]))), abs=2e-3)
    out = {g: summarise(ride(linear_controller_params(exp, env, linear_gains(10.0, 2.5, 1.0, 1.0, g))))
           for g in (0.0, 0.02, -0.01)}
    assert out[0.0]["balanced_fraction"] == 1.0 and out[0.02]["balanced_fraction"] == 1.0
    assert out[0.02]["mean_progress_ratio"] > out[0.0]["mean_progress_ratio"] + 0.3
    assert out[-0.01]["mean_progress_ratio"] < out[0.0]["mean_progress_ratio"] - 0.1


def test_the_linear_controller_scripts_grid_axes_and_speed_are_checked(capsys, tmp_path):
    """`bicycle_linear_controllers.py --kp/--a/--b/--kd` take comma-separated numbers, and --speed needs
    an MJX body: a bad value is named before anything is ridden or written; the axes given are the
    grid ridden (not the script's defaults)."""
    import json

    import pytest

    script = load_script("bicycle_linear_controllers")
    for argv, msg in ((["--kp", "2,x"], "argument --kp: expected comma-separated numbers, got '2,x' (expected a "
                                        "finite number, got 'x')"),
                      (["--kd", ""], "argument --kd: expected one or more comma-separated numbers, got ''"),
                      (["--write-checkpoint", str(tmp_path / "w"), "--gains", "1,2,3"],
                       "--gains must be four numbers kp,a,b,kd or five kp,a,b,kd,goal_lean, got 3: [1.0, 2.0, 3.0]"),
                      (["--body", "analytic", "--speed", "3"], "the analytic body rides at Randløv's 10 km/h")):
        with pytest.raises(SystemExit) as e:
            script.main(argv)
        assert e.value.code == 2 and msg in capsys.readouterr().err
    out = tmp_path / "grid.json"
    assert script.main(["--body", "analytic", "--rides", "2", "--steps", "10", "--kp", "3", "--a", "1,2", "--b", "0",
                        "--kd", "0.1", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["controllers"]
    assert sorted((r["kp"], r["a"], r["b"], r["kd"]) for r in rows) == [(3.0, 1.0, 0.0, 0.1), (3.0, 2.0, 0.0, 0.1)]


def test_the_progress_bound_rides_the_turn_then_straight_path(capsys):
    """scripts/bicycle_progress_bound.py: a goal dead ahead scores 1 (all the ride is gained); a goal 90
    degrees off, turned toward on a 5 m circle and then ridden at, scores the closed form (the arc to
    the tangent point, then the tangent: D - t + (L - r theta) over L); a deeper lean scores more."""
    import math

    import pytest

    script = load_script("bicycle_progress_bound")
    v, D, r = 2.78, 30.0, 5.0
    lean = math.degrees(math.atan(v ** 2 / (script.G * r)))
    assert script.mean_progress_ratio(v, D, lean, goal_angle_deg=0.0, angles=1) == pytest.approx(1.0, abs=1e-9)
    L = v * 10.0
    t = math.sqrt((D - r) ** 2 - r ** 2)
    theta = math.pi - math.acos(r / (D - r))
    want = (D - t + (L - r * theta)) / L
    assert script.mean_progress_ratio(v, D, lean, goal_angle_deg=90.0, angles=1) == pytest.approx(want, abs=2e-3)
    assert script.mean_progress_ratio(v, D, 6.0) < script.mean_progress_ratio(v, D, 10.0)
    # the seconds spent leaning: none for the goal ahead, the arc's r theta / v for the goal 90 degrees off
    assert script.ride(v, D, lean, goal_angle_deg=0.0, angles=1)[1][0] == 0.0
    assert script.ride(v, D, lean, goal_angle_deg=90.0, angles=1)[1][0] == pytest.approx(r * theta / v, abs=0.01)
    # the task's lean barrier: flat to 6 degrees (pi/30), tanh((9/6 - 1)^8) at 9
    assert script.lean_penalty_per_step(5.9) == 0.0
    assert script.lean_penalty_per_step(9.0) == pytest.approx(math.tanh(0.5 ** 8), rel=1e-5)
    with pytest.raises(ValueError, match="lean_deg must be between 0 and 90 degrees, got 95"):
        script.mean_progress_ratio(v, D, 95)
    for argv, msg in ((["--cases", "5:54,3"], "argument --cases: expected comma-separated speed:distance pairs, got "
                                              "'5:54,3' (expected speed:distance, got '3')"),
                      (["--leans", "4,deep"], "argument --leans: expected comma-separated numbers, got '4,deep'")):
        with pytest.raises(SystemExit) as e:
            script.main(argv)
        assert e.value.code == 2 and msg in capsys.readouterr().err


def test_the_open_loop_oracle_rides_the_controller_at_zero_and_climbs_each_ride(tmp_path, capsys):
    """scripts/bicycle_open_loop_oracle.py: with its corrections at zero a ride is the controller's own
    ride through the rollout core (`evaluate`: the same return and progress ratio, ride for ride); one
    small Adam step on the corrections raises every ride's return (a wrong-signed or missing gradient
    lowers it or leaves it); the best corrections never score below the controller; bad options are
    refused with the value and what is allowed."""
    import json

    import jax
    import pytest

    from mbptt_mjx.commands import bicycle as cmd
    from mbptt_mjx.commands.common import load_checkpoint

    script = load_script("bicycle_open_loop_oracle")
    train, ts, _ = load_checkpoint(str(GOAL90), lambda m: cmd.rebuild(m, horizon=40))
    params = jax.tree_util.tree_map(lambda x: x[0], ts.params)
    keys = jax.random.split(jax.random.key(1), 4)
    starts = jax.vmap(train.env.reset)(keys)
    ref = jax.tree_util.tree_map(np.asarray, evaluate(train.env, train.policy, params, keys))
    one_step = script.optimise(train.env, train.policy, params, starts, iterations=2, lr=1e-4, every=1)
    np.testing.assert_allclose(one_step["controller"]["return"], ref["return"], rtol=1e-6)
    np.testing.assert_allclose(one_step["controller"]["progress_ratio"], ref["progress_ratio"], rtol=1e-6)
    assert [r["iteration"] for r in one_step["history"]] == [0, 1, 2]
    # iteration 1's returns are those of the corrections after one step: each ride's own climbed
    assert one_step["history"][1]["mean_return"] > one_step["history"][0]["mean_return"]
    assert np.all(one_step["best"]["return"] > one_step["controller"]["return"])
    assert np.any(one_step["best_corrections"] != 0)
    with pytest.raises(ValueError, match="lr must be a positive number, got 0"):
        script.optimise(train.env, train.policy, params, starts, iterations=1, lr=0)
    for argv, msg in ((["x", "--rides", "0"], "argument --rides: expected a positive integer, got 0"),
                      (["x", "--lr", "-1"], "argument --lr: expected a positive number, got -1.0")):
        with pytest.raises(SystemExit) as e:
            script.main(argv)
        assert e.value.code == 2 and msg in capsys.readouterr().err
    assert script.main([str(tmp_path / "none"), "--rides", "2"]) == 2
    assert "does not exist" in capsys.readouterr().err
    # the fit: the actor moves toward the corrected rides' actions (its error falls), and not elsewhere
    obs, actions, alive = script.recorded_rides(train.env, train.policy, params, starts, one_step["best_corrections"])
    assert obs.shape == (4, 40, 6) and actions.shape == (4, 40, 2) and bool(alive.all())
    fitted, losses = script.distill(train.actor, params, obs, actions, alive, steps=200, lr=1e-3)
    assert losses[-1] < 0.5 * losses[0], losses
    with pytest.raises(ValueError, match="steps must be a positive integer, got 0"):
        script.distill(train.actor, params, obs, actions, alive, steps=0, lr=1e-3)
    # the command: its rides are `mbptt bicycle eval --episodes 2 --seed 1`'s (the checkpoint's first seed),
    # and --distill writes a run folder that eval reads
    run = tmp_path / "fitted"
    assert script.main([str(GOAL90), "--rides", "2", "--iterations", "1", "--out", str(tmp_path / "o.json"),
                        "--save-corrections", str(tmp_path / "u.npy"), "--distill", str(run),
                        "--distill-steps", "20"]) == 0
    got = json.loads((tmp_path / "o.json").read_text())
    full, ts_full, full_meta = load_checkpoint(str(GOAL90), cmd.rebuild)
    want = cmd.evaluate_checkpoint(full, ts_full, 2, 1)["per_seed"][0]
    assert got["summary"]["controller"]["mean_progress_ratio"] == pytest.approx(want["mean_progress_ratio"], rel=1e-6)
    assert got["summary"]["best"]["mean_return"] >= got["summary"]["controller"]["mean_return"]
    assert len(got["rides_detail"]) == 2 and got["iterations_done"] == 1 and got["steps"] == 1000
    fit_train, fit_ts, fit_meta = load_checkpoint(str(run), cmd.rebuild)
    assert fit_meta["distilled_from"]["rides"] == 2 and fit_meta["config"] == full_meta["config"]
    assert not np.allclose(np.asarray(fit_ts.params[-1]["w"]), np.asarray(ts_full.params[-1]["w"])[:1])
    capsys.readouterr()
    for argv, msg in (([str(GOAL90), "--rides", "3", "--corrections", str(tmp_path / "u.npy"), "--distill",
                        str(tmp_path / "f2")], "holds shape (2, 1000, 2); this checkpoint's rides (--rides 3) need "
                                               "(3, 1000, 2)"),
                      ([str(GOAL90), "--rides", "2", "--distill", str(run)], "the folder exists and is not empty")):
        assert script.main(argv) == 2
        assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        script.main([str(GOAL90), "--corrections", str(tmp_path / "u.npy")])
    assert e.value.code == 2 and "--corrections is only used by --distill" in capsys.readouterr().err


def test_a_memory_cell_wraps_any_bicycle_body_and_round_trips():
    """`BicycleConfig(memory=...)` puts the cell inside the env step on any body (the task's observation
    plus the memory's m values, the actions plus the cell's k x m inputs), the task's extras still
    reachable through the wrapper; the default is the thesis's memoryless bicycle, exactly the plain
    BicycleEnv; the config round-trips through a checkpoint's JSON (an older one without the fields
    reads as memoryless), and a bad cell or node count is refused by name."""
    import jax
    import pytest

    from mbptt_mjx.memory import MemoryEnv
    from mbptt_mjx.tasks.bicycle import BicycleEnv

    plain = make_env(BicycleConfig())
    assert isinstance(plain, BicycleEnv)
    for memory, k in (("mgu", 2), ("lstm", 4)):
        cfg = BicycleConfig(memory=memory, memory_nodes=3)
        env = make_env(cfg)
        assert isinstance(env, MemoryEnv) and env.body.name == "analytic" and env.cfg == plain.cfg
        assert (env.obs_size, env.action_size) == (plain.obs_size + 3, plain.action_size + k * 3)
        bike, goal = env.sample_start(jax.random.key(0))
        s = env.reset_to(bike, goal)
        assert s.obs.shape == (plain.obs_size + 3,)
        np.testing.assert_array_equal(s.obs[:plain.obs_size], plain.reset_to(bike, goal).obs)
        assert BicycleConfig.from_json(cfg.to_json()) == cfg
    # compare's controlled ride starts from (bike, goal) with a fresh memory, and rides it
    from mbptt_mjx.experiments.bicycle import controlled_ride
    from mbptt_mjx.policy import apply_actor, init_actor

    params = init_actor(jax.random.key(1), cfg.actor, env.obs_size, env.action_size)
    ride = controlled_ride(env, lambda p, o: apply_actor(cfg.actor, p, o), params, bike, goal, 5)
    assert np.asarray(ride.omega).shape == (6,) and np.isfinite(np.asarray(ride.omega)).all()
    old = BicycleConfig().to_json()
    del old["memory"], old["memory_nodes"]
    assert BicycleConfig.from_json(old) == BicycleConfig() and BicycleConfig().memory == "none"
    with pytest.raises(ValueError, match="unknown memory type 'lstn'.*none, identity, mgu"):
        BicycleConfig(memory="lstn")
    with pytest.raises(ValueError, match="memory-nodes must be >= 0, got -1"):
        BicycleConfig(memory="mgu", memory_nodes=-1)
