"""`mbptt render` and mbptt_mjx.render: frames, the agent where the state says, videos, clear errors.

Tiny sizes and few frames; one trained checkpoint per module (analytic body),
one MJX-body checkpoint for the test that renders it.
"""

import json
from pathlib import Path

import mediapy
import numpy as np
import pytest

from mbptt_mjx.cli import main
from mbptt_mjx.render import gl, video
from mbptt_mjx.render.organism import AGENT_RADIUS, Episode, OrganismScene, rollout_episodes

TINY = ["--memory", "mgu", "--memory-nodes", "3", "--hidden", "8", "--horizon", "10", "--batch-size", "8",
        "--eval-every", "20", "--val-episodes", "16", "--no-progress", "--no-figures"]
STEPS = 10


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("poe")
    assert main(["organism", "train", *TINY, "--iterations", "40", "--seeds", "2", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def trained(run_dir):
    from mbptt_mjx.commands.common import load_checkpoint
    from mbptt_mjx.commands.render import rebuild
    from mbptt_mjx.learn.train import unstack

    train, ts, _ = load_checkpoint(str(run_dir), rebuild)
    return train, unstack(ts.params, 0)


@pytest.fixture(scope="module")
def episodes(trained):
    return rollout_episodes(*trained, episodes=3, seed=7)


def still(ep: Episode) -> Episode:
    """The same episode with an agent that never moves."""
    return ep._replace(pos=np.repeat(ep.pos[:1], len(ep.pos), axis=0))


def agent_centroid(img: np.ndarray) -> np.ndarray:
    """(column, row) centre of the agent's orange-red pixels."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    rows, cols = np.nonzero((r > 150) & (g < 130) & (b < 90) & (r - g > 80))
    assert len(rows) > 5, "agent not found in the frame"
    return np.array([cols.mean(), rows.mean()])


def test_rendered_episodes_are_the_training_rollouts(trained, episodes):
    import jax

    train, params = trained
    states = train.draw(jax.random.key(7), 3)
    ret, _ = train.returns(params, states)
    np.testing.assert_allclose([e.reward.sum() for e in episodes], np.asarray(ret), rtol=1e-6)
    assert all(e.pos.shape == (STEPS + 1, 2) and e.sensor.shape == (STEPS + 1,) for e in episodes)
    np.testing.assert_allclose(episodes[0].sensor[1:], episodes[0].reward, rtol=1e-6)  # r_t = d(p_{t+1})
    assert np.abs(np.diff(episodes[0].pos, axis=0)).max() > 1e-3  # the agent does move


def test_frames_have_the_right_shape(episodes):
    with OrganismScene(64, 48, "oblique") as scene:
        tile = scene.render(episodes[0], 0.0)
        assert tile.shape == (48, 64, 3) and tile.dtype == np.uint8
        frames = list(video.frames(lambda i, s: scene.render(episodes[i], s), 3, np.array([0.0, 0.5]),
                                   "grid", 130, 100))
    assert len(frames) == 2 and all(f.shape == (100, 130, 3) for f in frames)
    assert video.tile_size("grid", 3, 130, 100) == (65, 50) and video.grid_shape(3) == (2, 2)


def test_content_changes_as_the_agent_moves_and_only_then(episodes):
    ep = episodes[0]
    with OrganismScene(96, 72, "top", overlay=False) as scene:
        moving = [scene.render(ep, s).astype(int) for s in (0, STEPS // 2, STEPS)]
        frozen = [scene.render(still(ep), s).astype(int) for s in (0, STEPS // 2, STEPS)]
    assert np.abs(moving[1] - moving[0]).sum() > 0 and np.abs(moving[2] - moving[1]).sum() > 0
    assert all(np.array_equal(f, frozen[0]) for f in frozen)  # nothing moves: nothing changes
    # the overlay tracks step and reward: the same pose with text differs where the text is
    with OrganismScene(96, 72, "top") as scene:
        a, b = scene.render(still(ep), 0), scene.render(still(ep), STEPS)
    diff = np.nonzero(np.abs(a.astype(int) - b.astype(int)).sum(axis=2))
    assert len(diff[0]) and diff[0].max() < 72 // 2 and diff[1].max() < 96 * 3 // 4  # the top-left text box only


def test_the_agent_is_drawn_where_the_state_says(episodes):
    """Fixed top-down orthographic camera: pixel = centre + (x - cx, -(y - cy)) * height / fovy."""
    size = 320
    with OrganismScene(size, size, "top", overlay=False) as scene:
        cam = scene.model.camera("top")
        assert int(scene.model.cam_projection[cam.id]) == 1  # orthographic
        fovy, (cx, cy) = float(scene.model.cam_fovy[cam.id]), scene.model.cam_pos[cam.id, :2]
        checked = 0
        for ep in episodes[:2]:
            for t in (0, 3, STEPS):
                x, y = ep.pos[t]
                want = np.array([size / 2 + (x - cx) * size / fovy, size / 2 - (y - cy) * size / fovy])
                got = agent_centroid(scene.render(ep, float(t)))
                assert np.abs(got - want).max() < 2.0, (t, got, want)
                checked += 1
        # and the agent rests on the food surface: its height is its density (never below the floor)
        ep = episodes[0]
        scene.pose(ep, 2.0)
        z = scene.data.xpos[scene.model.body("agent").id, 2]
        d = ep.food_z + np.exp(-np.sum((ep.pos[2] - ep.food_xy) ** 2) / 8.0)
        assert z == pytest.approx(max(d, 0.0) + AGENT_RADIUS)
    assert checked == 6


def test_render_command_writes_an_mp4_that_reads_back(run_dir, tmp_path, capsys):
    out, poster = tmp_path / "v.mp4", tmp_path / "p.png"
    code = main(["render", str(run_dir), "--out", str(out), "--poster", str(poster), "--episodes", "2",
                 "--width", "96", "--height", "64", "--frames-per-step", "1", "--fps", "5", "--no-progress",
                 "--json"])
    stdout, _ = capsys.readouterr()
    assert code == 0
    r = json.loads(stdout)  # exactly one JSON object on stdout
    assert r == {"video": str(out), "poster": str(poster), "frames": STEPS + 1, "fps": 5.0, "episodes": 2}
    v = mediapy.read_video(str(out))
    assert v.shape == (STEPS + 1, 64, 96, 3)
    assert mediapy.read_image(str(poster)).shape[:2] == (64, 96)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_sequence_layout_and_gif(run_dir, tmp_path, capsys):
    out = tmp_path / "v.gif"
    code = main(["render", str(run_dir), "--out", str(out), "--episodes", "2", "--layout", "sequence",
                 "--width", "48", "--height", "32", "--frames-per-step", "1", "--camera", "top", "--no-progress"])
    stdout, _ = capsys.readouterr()
    assert code == 0 and stdout.split() == [str(out)]  # only the written path
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert mediapy.read_video(str(out)).shape[:3] == (2 * (STEPS + 1), 32, 48)


def test_an_mjx_body_checkpoint_renders(tmp_path, capsys):
    run = tmp_path / "mjx"
    assert main(["organism", "train", "--body", "mjx", *TINY, "--horizon", "4", "--iterations", "2",
                 "--eval-every", "2", "--out", str(run)]) == 0
    out = tmp_path / "mjx.mp4"
    assert main(["render", str(run), "--out", str(out), "--episodes", "1", "--width", "64", "--height", "48",
                 "--frames-per-step", "2", "--no-progress", "--json"]) == 0
    assert json.loads(capsys.readouterr()[0])["frames"] == 4 * 2 + 1
    assert mediapy.read_video(str(out)).shape[0] == 9


def render_error(args, capsys):
    code = main(["render", *args])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    return err


def test_missing_and_corrupt_checkpoints_fail_clearly(tmp_path, capsys):
    err = render_error([str(tmp_path / "nope.npz"), "--out", str(tmp_path / "v.mp4")], capsys)
    assert "does not exist" in err and "nope.npz" in err
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a checkpoint")
    assert "corrupt" in render_error([str(bad), "--out", str(tmp_path / "v.mp4")], capsys)
    assert "holds no checkpoint" in render_error([str(tmp_path), "--out", str(tmp_path / "v.mp4")], capsys)
    assert not (tmp_path / "v.mp4").exists()


def test_unknown_camera_and_unwritable_output_fail_clearly(run_dir, tmp_path, capsys):
    err = render_error([str(run_dir), "--out", str(tmp_path / "v.mp4"), "--camera", "nope"], capsys)
    assert "unknown camera 'nope'" in err and "top" in err and "oblique" in err
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    err = render_error([str(run_dir), "--out", str(blocker / "v.mp4")], capsys)
    assert "cannot write" in err and "not writable" in err
    err = render_error([str(run_dir), "--out", str(tmp_path / "v.mp4"), "--width", "63", "--height", "48"], capsys)
    assert "even width and height" in err


def test_no_gl_stack_fails_with_the_packages_to_install(run_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(gl, "_chosen", None)

    def missing(name):
        raise ImportError(f"lib{name.upper()}.so: cannot open shared object file")

    monkeypatch.setattr(gl, "_probe", missing)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    err = render_error([str(run_dir), "--out", str(tmp_path / "v.mp4")], capsys)
    assert "no OpenGL" in err and "apt-get install" in err and "libegl1" in err and "libosmesa6" in err
    assert "egl" in err and "osmesa" in err  # both were tried
    monkeypatch.setenv("MUJOCO_GL", "nonexistent")
    err = render_error([str(run_dir), "--out", str(tmp_path / "v.mp4")], capsys)
    assert "MUJOCO_GL='nonexistent'" in err and "MUJOCO_GL=egl" in err
    assert not (tmp_path / "v.mp4").exists()


# ---- the analytic bicycle ---------------------------------------------------------------
BIKE_RUN = Path(__file__).resolve().parents[1] / "assets" / "bicycle" / "goal90"  # the committed run


@pytest.fixture(scope="module")
def rides():
    from mbptt_mjx.commands.common import load_checkpoint
    from mbptt_mjx.commands.render import rebuild
    from mbptt_mjx.learn.train import unstack
    from mbptt_mjx.render.bicycle import rollout_rides

    train, ts, _ = load_checkpoint(str(BIKE_RUN), rebuild)
    return rollout_rides(train, unstack(ts.params, 0), 2, 0)


def test_the_bicycle_is_posed_from_the_analytic_state(rides):
    """The scene is the MJCF bicycle (randlov set), its joints posed from the analytic state: the hubs stand
    over the contact points, the tyres touch the ground, roll, lean and steer go the state's way, the wheels roll."""
    from mbptt_mjx.bodies import bicycle_mjcf
    from mbptt_mjx.render.bicycle import BicycleScene

    r = 0.34
    ride = rides[0]
    t = 400
    assert np.hypot(ride.xf[t] - ride.xf[0], ride.yf[t] - ride.yf[0]) > 5  # it rode somewhere
    assert np.abs(ride.omega[:t]).max() > 0.01 and np.abs(ride.lean).max() > 0.005  # it rolled and leaned
    with BicycleScene(32, 24, "follow", overlay=False) as scene:
        m, d = scene.model, scene.data
        # the scene's bicycle is the committed randlov model: the same bodies, joints and masses
        bike = bicycle_mjcf.model("randlov")
        for name in ("rear_frame", "rider", "rear_wheel", "fork", "front_wheel"):
            np.testing.assert_allclose(m.body(name).pos, bike.body(name).pos)
            assert m.body(name).mass == pytest.approx(bike.body(name).mass[0])
        assert m.jnt_type[m.joint("root").id] == mujoco_free()

        def check(ride, t):
            scene.pose(ride, t)
            omega, psi = ride.omega[t], ride.psi[t]
            left = np.array([-np.cos(psi), -np.sin(psi), 0.0])  # the rider's left, heading (-sin, cos)
            up = np.array([0.0, 0.0, 1.0])
            hub_offset = r * np.sin(omega) * left + r * np.cos(omega) * up  # roll omega > 0 leans to the left
            for body, x, y in (("rear_wheel", ride.xb[t], ride.yb[t]), ("front_wheel", ride.xf[t], ride.yf[t])):
                hub = d.xpos[m.body(body).id]
                np.testing.assert_allclose(hub, np.array([x, y, 0.0]) + hub_offset, atol=1e-6, err_msg=body)
                axle = d.xmat[m.body(body).id].reshape(3, 3)[:, 1]  # the wheel's hinge axis (model y)
                assert hub[2] - r * np.sqrt(1 - axle[2] ** 2) == pytest.approx(0.0, abs=1e-3)  # the tyre's lowest point
            # the frame's up axis is the roll's, its forward axis the heading
            frame = d.xmat[m.body("rear_frame").id].reshape(3, 3)
            np.testing.assert_allclose(frame[:, 2], hub_offset / r, atol=1e-9)
            np.testing.assert_allclose(frame[:, 0], [-np.sin(psi), np.cos(psi), 0.0], atol=1e-9)
            return frame

        check(ride, t)
        check(ride, 0)
        # the wheels are rolled by the distance travelled / r (no slip)
        travelled = np.sum(np.hypot(np.diff(ride.xb[: t + 1]), np.diff(ride.yb[: t + 1])))
        assert d.qpos[m.jnt_qposadr[m.joint("rear_wheel").id]] == 0.0  # after check(ride, 0)
        scene.pose(ride, t)
        assert d.qpos[m.jnt_qposadr[m.joint("rear_wheel").id]] == pytest.approx(travelled / r)
        assert travelled / r > 25  # more than four turns

        # roll, lean and steer directions: heading +y (psi = 0), the rider's left is -x
        def posed(omega=0.0, theta=0.0, lean=0.0):
            p = ride._replace(omega=np.full_like(ride.omega, omega), theta=np.full_like(ride.theta, theta),
                              lean=np.full_like(ride.lean, lean), psi=np.zeros_like(ride.psi),
                              xb=np.zeros_like(ride.xb), yb=np.zeros_like(ride.yb),
                              xf=np.zeros_like(ride.xf), yf=np.full_like(ride.yf, 1.11))
            check(p, 0)
            return d.xpos[m.body("rider").id].copy()

        upright = posed()
        assert upright == pytest.approx([0.0, 0.45, 1.24])  # Randløv's rider: l - c ahead, h + d_cm up
        rolled = posed(omega=0.3)
        assert rolled[0] == pytest.approx(-1.24 * np.sin(0.3)) and rolled[2] == pytest.approx(1.24 * np.cos(0.3))
        leaned = posed(lean=0.02)  # d > 0: the rider's mass moves to the left
        np.testing.assert_allclose(leaned - upright, [-0.02, 0.0, 0.0], atol=1e-9)
        posed(theta=0.5)  # theta > 0: the front wheel points left of the heading
        forward = d.xmat[m.body("front_wheel").id].reshape(3, 3)[:, 0]
        assert np.arctan2(-forward[0], forward[1]) == pytest.approx(0.5)
        assert d.xpos[m.body("fork").id] == pytest.approx([0.0, 1.11, 0.34])
        frame = scene.render(ride, t)
        assert frame.shape == (24, 32, 3) and frame.dtype == np.uint8


def mujoco_free():
    import mujoco

    return mujoco.mjtJoint.mjJNT_FREE


def test_a_bicycle_checkpoint_renders_in_real_time_and_reads_back(tmp_path, capsys):
    out = tmp_path / "bike.mp4"
    assert main(["render", str(BIKE_RUN), "--out", str(out), "--episodes", "1", "--width", "64", "--height", "48",
                 "--fps", "2", "--camera", "overview", "--no-progress", "--json"]) == 0
    r = json.loads(capsys.readouterr()[0])
    assert r["frames"] == 21  # 1,000 steps of 0.01 s at 2 frames/s: steps 0, 50, ..., 1000
    assert mediapy.read_video(str(out)).shape == (21, 48, 64, 3)
    err = render_error([str(BIKE_RUN), "--out", str(tmp_path / "v.mp4"), "--camera", "oblique"], capsys)
    assert "unknown camera 'oblique'" in err and "follow" in err and "overview" in err


# ---- an MJX bicycle ----------------------------------------------------------------
def test_an_mjx_bicycle_ride_is_drawn_as_its_own_simulated_model(tmp_path):
    """An MJX body's ride is drawn in the scene of that body's own spec (the benchmark bicycle: head angle,
    trail), every joint set from the qpos it recorded: each body of the drawn bicycle stands where CPU MuJoCo's
    kinematics of the body's own model puts it, the drawn tyres touch the ground at the contact points the task
    saw, and the video has one frame per 0.1 s at 10 frames/s. Catches a ride posed from the analytic
    equations' state (the randlov geometry: the fork and front wheel off by the trail and head angle), a
    frame drawn from another step's qpos, and the wrong spec."""
    import mujoco

    from mbptt_mjx.experiments.bicycle import BicycleConfig, make_env
    from mbptt_mjx.learn.train import TrainConfig, make_train, unstack
    from mbptt_mjx.render.bicycle import BicycleScene, is_physical, rollout_rides, write_video
    from mbptt_mjx.tasks.bicycle import BicycleTaskConfig

    steps = 30
    exp = BicycleConfig(body="mjx-benchmark", task=BicycleTaskConfig(horizon=steps))
    train = make_train(make_env(exp), exp.actor, TrainConfig(iterations=1, batch_size=1, val_episodes=1))
    params = unstack(train.init([0]).params, 0)
    body = train.env.body
    assert is_physical(body) and not is_physical(make_env(BicycleConfig()).body)
    (ride,) = rollout_rides(train, params, 1, 3)
    m_body = body.mj_model
    assert ride.qpos.shape == (steps + 1, m_body.nq)
    assert np.hypot(*(ride.qpos[steps, :2] - ride.qpos[0, :2])) > 0.25 * 5.0 * steps * 0.01  # it rode on
    ref = mujoco.MjData(m_body)
    with BicycleScene(32, 24, "follow", overlay=False, bike_spec=body.spec) as scene:
        m, d = scene.model, scene.data
        assert m.nq == m_body.nq
        for t in (0, 17, steps):
            scene.pose(ride, t)
            ref.qpos[:] = ride.qpos[t]
            mujoco.mj_kinematics(m_body, ref)
            for name in ("rear_frame", "rider", "fork", "rear_wheel", "front_wheel"):
                np.testing.assert_allclose(d.xpos[m.body(name).id], ref.xpos[m_body.body(name).id], atol=1e-9,
                                           err_msg=f"{name} at step {t}")
            # the drawn front tyre's lowest point is the front contact the task saw (float32 ride: 1e-5 m)
            hub, axle = d.xpos[m.body("front_wheel").id], d.xmat[m.body("front_wheel").id].reshape(3, 3)[:, 1]
            down = np.cross(axle, np.cross([0.0, 0.0, -1.0], axle))
            low = hub + body.front_radius * down / np.linalg.norm(down)
            np.testing.assert_allclose(low[:2], [ride.xf[t], ride.yf[t]], atol=1e-5, err_msg=f"front tyre, step {t}")
            assert abs(low[2]) < 2e-3  # on the ground, within the soft contact's penetration
        # the rear frame at another step is somewhere else: each frame is posed from its own step
        scene.pose(ride, 0)
        assert np.hypot(*(d.xpos[m.body("rear_frame").id][:2] - ref.xpos[m_body.body("rear_frame").id][:2])) > 0.5
        # the benchmark's fork is not the randlov one: the scene is the body's own model
        randlov = mujoco.MjModel.from_xml_path(str(Path(__file__).resolve().parents[1] / "models" / "bicycle_randlov.xml"))
        assert not np.allclose(m.body("fork").pos, randlov.body("fork").pos)
    out = tmp_path / "mjx_bike.mp4"
    r = write_video(train, params, out, episodes=1, seed=3, width=32, height=24, fps=10, progress=False)
    assert r["frames"] == steps // 10 + 1
    assert mediapy.read_video(str(out)).shape == (steps // 10 + 1, 24, 32, 3)
