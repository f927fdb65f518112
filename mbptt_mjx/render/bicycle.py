"""Offscreen frames of a bicycle ride: the analytic (Randløv) body drawn as the MJCF bicycle, or an MJX body's
own MJCF bicycle posed from its own joint positions.

An MJX body's ride (``mjx-randlov``, ``mjx-benchmark``) is drawn in the scene of
that body's own spec (``body.spec``: its parameter set with its contact
settings), every joint set from the ``qpos`` the ride recorded: what is drawn is
the simulated bicycle itself, head angle, trail and tyre contacts included.

For the analytic body the scene is the physical bicycle of :mod:`mbptt_mjx.bodies.bicycle_mjcf`
(the ``randlov`` parameter set: built by
:func:`~mbptt_mjx.bodies.bicycle_mjcf.build_mjcf` from the env's own
``BicycleParams``, so it is models/bicycle_randlov.xml for the defaults) with
the scene added to its MJCF by :func:`scene_mjcf` (dm_control.mjcf): the floor
restyled, lights, a sky, a goal marker, the path markers, the follow and
overview cameras, and visual-only tyres and a head on the bicycle's own bodies
(contype = conaffinity = 0, mass 0: the physics is untouched; nothing is
simulated anyway).

Rides come from the project's one rollout core
(:func:`mbptt_mjx.learn.rollout.rollout` with ``record=True``); each frame
poses an analytic ride's bicycle joints from the analytic state (:meth:`BicycleScene.pose`,
MuJoCo's z up; the model's own axes: x forward, y left):

* free joint "root" of the rear frame (origin at the rear wheel centre):
  orientation = yaw by psi + pi/2 about z (the analytic heading is
  (-sin psi, cos psi), the model's forward is its x), then the roll -omega
  about the model's x (Randløv's omega > 0 leans the bicycle to its left, and
  a positive rotation about x tips the top towards -y, the right); position =
  the back tyre's contact point (xb, yb, 0) plus the rotated (0, 0, r): the
  rear tyre touches the ground at the contact point and the frame's height is
  r cos omega;
* hinge "steer" (vertical in the frame, through the front wheel centre, as in
  Randløv's model) = theta (positive: a left turn);
* hinges "rear_wheel", "front_wheel" = the distance each contact point has
  travelled / r (rolling without slip);
* slide "lean" of the rider (along the frame's y, left positive, as Randløv's
  d > 0 acts like more omega) = the lean d the actor commands at that state
  (the task's lean noise, when it has any, is not drawn).

Frames are taken every ``stride`` control steps (0.01 s each): ``stride = 1 /
(fps dt)`` plays a ride in real time.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mbptt_mjx.render import gl
from mbptt_mjx.render.organism import draw_overlay

CAMERAS = ("follow", "overview")
FIELDS = ("omega", "theta", "xf", "yf", "xb", "yb", "psi")
PATH_MARKERS = 200  # path segments the scene holds (the path is drawn with at most this many)
TYRE_SEGMENTS = 16  # capsules per visual tyre


class Ride(NamedTuple):
    """One rolled-out ride, as host arrays ((T+1,) each: the start first)."""

    omega: np.ndarray  # roll (rad; > 0: leaning left)
    theta: np.ndarray  # steer (rad; > 0: a left turn)
    xf: np.ndarray  # front tyre contact (m)
    yf: np.ndarray
    xb: np.ndarray  # back tyre contact (m)
    yb: np.ndarray
    psi: np.ndarray  # heading (rad; forward = (-sin psi, cos psi))
    lean: np.ndarray  # the lean d the actor commands at each state (m; > 0: left), the last one repeated
    goal: np.ndarray  # (2,)
    reward: np.ndarray  # (T,)
    goal_radius: float
    dt: float
    qpos: np.ndarray | None = None  # (T+1, nq): an MJX body's own joint positions (None: the analytic body)

    @property
    def steps(self) -> int:
        return len(self.reward)

    def travelled(self) -> tuple[np.ndarray, np.ndarray]:
        """(back, front): distance each tyre's contact point has travelled, (T+1,) from 0."""
        def path(x, y):
            return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])

        return path(self.xb, self.yb), path(self.xf, self.yf)


def rollout_rides(train: Any, params: Any, episodes: int, seed: int) -> list[Ride]:
    """`episodes` rides drawn from `seed`, rolled out with one seed's `params`."""
    import jax
    import jax.numpy as jnp

    from mbptt_mjx.learn.rollout import rollout

    env = train.env

    def one(s):
        _, traj = rollout(env, train.policy, params, s, train.horizon, record=True)
        b0, bikes = env.body.bike(s.body), jax.vmap(env.body.bike)(traj.state.body)
        obs = jnp.concatenate([s.obs[None], traj.state.obs])  # the actor's input at every state
        lean = jax.vmap(lambda o: env.actions(train.policy(params, o))[1])(obs)
        lean = jnp.concatenate([lean[:-1], lean[-2:-1]])  # the last state acts no more: hold the last lean
        fields = [jnp.concatenate([getattr(b0, f)[None], getattr(bikes, f)]) for f in FIELDS]
        qpos = jnp.concatenate([s.body.qpos[None], traj.state.body.qpos]) if physical else None
        return fields + [lean], traj.reward, qpos

    physical = is_physical(env.body)
    states = train.draw(jax.random.key(seed), episodes)
    fields, reward, qpos = jax.jit(jax.vmap(one))(states)
    fields, reward, goal = [np.asarray(f) for f in fields], np.asarray(reward), np.asarray(states.task.goal)
    return [Ride(*(f[i] for f in fields), goal[i], reward[i], float(env.cfg.goal_radius), float(env.params.dt),
                 None if qpos is None else np.asarray(qpos[i]))
            for i in range(episodes)]


def is_physical(body: Any) -> bool:
    """Whether `body` is a MuJoCo bicycle (an MJX body: its state carries its own qpos) rather than the
    analytic equations (drawn as the randlov MJCF bicycle posed from their state)."""
    return hasattr(body, "mj_model") and hasattr(body, "spec")


def _yaw(a: float) -> np.ndarray:
    return np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])


def frame_quat(psi: float, omega: float) -> np.ndarray:
    """Orientation of the rear frame (model axes: x forward, y left, z up): yaw psi + pi/2 about z,
    then the roll -omega about the frame's x (omega > 0 leans it to its left)."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mulQuat(q, _yaw(psi + np.pi / 2), np.array([np.cos(-omega / 2), np.sin(-omega / 2), 0.0, 0.0]))
    return q


def bicycle_spec(params: Any = None):
    """The MJCF bicycle the analytic body is drawn as: the ``randlov`` parameter set of `params`
    (the env's BicycleParams; None: the defaults, i.e. models/bicycle_randlov.xml)."""
    from mbptt_mjx.bodies import bicycle_mjcf

    return bicycle_mjcf.spec("randlov") if params is None else bicycle_mjcf.randlov_spec(params)


def scene_mjcf(bike_spec: Any = None):
    """The bicycle's dm_control.mjcf model with the scene added to it (see module docstring)."""
    from mbptt_mjx.bodies import bicycle_mjcf

    s = bicycle_spec() if bike_spec is None else bike_spec
    root = bicycle_mjcf.build_mjcf(s)
    root.model = f"bicycle_scene_{s.name}"
    vis = root.visual
    glob = getattr(vis, "global")
    glob.offwidth, glob.offheight = 1920, 1440
    vis.quality.shadowsize, vis.quality.offsamples = 0, 0
    vis.headlight.ambient, vis.headlight.diffuse, vis.headlight.specular = (0.45,) * 3, (0.5,) * 3, (0, 0, 0)
    vis.map.znear, vis.map.zfar = 0.05, 400
    a = root.asset
    a.add("texture", name="sky", type="skybox", builtin="gradient", rgb1=(0.97, 0.98, 1), rgb2=(0.78, 0.84, 0.92),
          width=64, height=64)
    a.add("texture", name="floor", type="2d", builtin="checker", rgb1=(0.93, 0.93, 0.9), rgb2=(0.84, 0.86, 0.82),
          width=200, height=200, mark="edge", markrgb=(0.72, 0.72, 0.7))
    a.add("material", name="floor", texture="floor", texrepeat=(0.25, 0.25), texuniform=True,  # 2 m squares
          reflectance=0)
    wb = root.worldbody
    ground = root.find("geom", "ground")
    ground.material, ground.size = "floor", (200, 200, 0.1)  # the bicycle's own ground, restyled
    root.find("light", "sun").castshadow = False
    wb.add("light", name="scene_sun", pos=(0, 0, 50), dir=(-0.3, 0.4, -1), directional=True, castshadow=False,
           diffuse=(0.5, 0.5, 0.5), specular=(0, 0, 0))
    visual = dict(contype=0, conaffinity=0, mass=0, group=1)

    # visual tyres (rings of capsules in each wheel's plane, x-z) and a head for the rider
    for name, radius in (("rear_wheel", s.rear_radius), ("front_wheel", s.front_radius)):
        wheel = root.find("body", name)
        rim = radius - 0.018
        pts = [(rim * math.cos(2 * math.pi * k / TYRE_SEGMENTS), 0.0, rim * math.sin(2 * math.pi * k / TYRE_SEGMENTS))
               for k in range(TYRE_SEGMENTS + 1)]
        for k in range(TYRE_SEGMENTS):
            wheel.add("geom", name=f"{name}_ring{k}", type="capsule", size=(0.018,), fromto=pts[k] + pts[k + 1],
                      rgba=(0.12, 0.12, 0.12, 1), **visual)
    rider = root.find("body", "rider")
    rider.add("geom", name="rider_head", type="sphere", size=(0.11,), pos=(0.05, 0, 0.42),
              rgba=(0.95, 0.8, 0.65, 1), **visual)

    goal = wb.add("body", name="goal", mocap=True)
    goal.add("geom", name="goal", type="cylinder", size=(1, 0.6), pos=(0, 0, 0.6), rgba=(0.95, 0.75, 0.1, 0.45),
             **visual)
    goal.add("geom", name="goal_pole", type="cylinder", size=(0.03, 1.4), pos=(0, 0, 1.4),
             rgba=(0.12, 0.12, 0.12, 1), **visual)
    goal.add("geom", name="goal_flag", type="box", size=(0.02, 0.35, 0.2), pos=(0, 0.35, 2.55),
             rgba=(0.85, 0.1, 0.1, 1), **visual)
    # the path of the front tyre: PATH_MARKERS capsules lying along their local x, length set per frame
    for k in range(PATH_MARKERS):
        b = wb.add("body", name=f"path{k}", mocap=True, pos=(0, 0, -1))
        b.add("geom", name=f"path{k}", type="capsule", size=(0.06, 0.1), pos=(0, 0, 0.02),
              quat=(math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0), rgba=(0.1, 0.3, 0.85, 0), **visual)
    chase = wb.add("body", name="chase", mocap=True)  # at the back tyre, yawed by psi only (forward +y)
    chase.add("camera", name="follow", mode="fixed", pos=(0, -5.5, 2.8), xyaxes=(1, 0, 0, 0, 0.42, 0.91), fovy=50)
    anchor = wb.add("body", name="anchor", mocap=True)  # between start and goal, the start at the bottom
    anchor.add("camera", name="overview", mode="fixed", pos=(0, -26, 34), xyaxes=(1, 0, 0, 0, 0.8, 0.6), fovy=45)
    return root


class BicycleScene(gl.Scene):
    """A mujoco.Renderer over the MJCF bicycle and its scene, posed from rides (see module docstring)."""

    def __init__(self, width: int, height: int, camera: str = "follow", *, overlay: bool = True,
                 bike_spec: Any = None):
        import mujoco

        if camera not in CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; the bicycle scene has {', '.join(CAMERAS)}")
        gl.select_backend()
        self.spec = bicycle_spec() if bike_spec is None else bike_spec
        self.mjcf = scene_mjcf(self.spec)
        self.model = mujoco.MjModel.from_xml_string(self.mjcf.to_xml_string(precision=12))
        self.data = mujoco.MjData(self.model)
        self.camera, self.width, self.height, self.overlay = camera, int(width), int(height), overlay
        self.renderer = gl.offscreen_renderer(self.model, self.width, self.height)
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0  # the model's centre-of-mass and sensor sites are not drawn
        m = self.model
        self._mocap = {b: m.body_mocapid[m.body(b).id] for b in ("goal", "chase", "anchor")}
        self._path_mocap = np.array([m.body_mocapid[m.body(f"path{k}").id] for k in range(PATH_MARKERS)])
        self._path_geom = np.array([m.geom(f"path{k}").id for k in range(PATH_MARKERS)])
        self._qpos = {j: m.jnt_qposadr[m.joint(j).id] for j in ("root", "steer", "rear_wheel", "front_wheel", "lean")}
        self._goal_geom = m.geom("goal").id
        self._ride, self._travelled = None, None

    def pose(self, ride: Ride, t: int) -> None:
        """Set the bicycle's joints and the markers from `ride` after `t` control steps (module docstring)."""
        import mujoco

        m, d, mc, q, s = self.model, self.data, self._mocap, self._qpos, self.spec
        if self._ride is not ride:
            self._ride, self._travelled = ride, ride.travelled()
        if ride.qpos is not None:  # an MJX ride: the body's own joints (the scene adds none of its own)
            if ride.qpos.shape[-1] != m.nq:
                raise ValueError(f"this ride has {ride.qpos.shape[-1]} joint positions, the scene's bicycle {m.nq}: "
                                 "draw an MJX ride in the scene of its own body's spec")
            d.qpos[:] = ride.qpos[t]
        else:
            back, front = self._travelled
            quat = frame_quat(ride.psi[t], ride.omega[t])
            hub = np.zeros(3)
            mujoco.mju_rotVecQuat(hub, np.array([0.0, 0.0, s.rear_radius]), quat)
            d.qpos[q["root"]:q["root"] + 3] = np.array([ride.xb[t], ride.yb[t], 0.0]) + hub
            d.qpos[q["root"] + 3:q["root"] + 7] = quat
            d.qpos[q["steer"]] = ride.theta[t]
            d.qpos[q["rear_wheel"]] = back[t] / s.rear_radius
            d.qpos[q["front_wheel"]] = front[t] / s.front_radius
            d.qpos[q["lean"]] = ride.lean[t]
        d.mocap_pos[mc["chase"]] = (ride.xb[t], ride.yb[t], 0.0)
        d.mocap_quat[mc["chase"]] = _yaw(ride.psi[t])
        m.geom_size[self._goal_geom, 0] = ride.goal_radius
        d.mocap_pos[mc["goal"]] = (ride.goal[0], ride.goal[1], 0.0)
        start = np.array([ride.xf[0], ride.yf[0]])
        mid, to_goal = (start + ride.goal) / 2, ride.goal - start
        d.mocap_pos[mc["anchor"]] = (mid[0], mid[1], 0.0)
        d.mocap_quat[mc["anchor"]] = _yaw(np.arctan2(-to_goal[0], to_goal[1]))  # start at the bottom
        self._pose_path(ride, t)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)

    def _pose_path(self, ride: Ride, t: int) -> None:
        """The front tyre's path so far: capsules on the ground, fading with age (unused ones invisible)."""
        m, d = self.model, self.data
        every = max(10, -(-ride.steps // PATH_MARKERS))
        idx = np.unique(np.r_[np.arange(0, t + 1, every), t])
        a = np.column_stack([ride.xf[idx[:-1]], ride.yf[idx[:-1]]])
        b = np.column_stack([ride.xf[idx[1:]], ride.yf[idx[1:]]])
        n = len(a)
        seg = b - a
        length = np.hypot(seg[:, 0], seg[:, 1])
        mid = (a + b) / 2
        yaw = np.arctan2(seg[:, 1], seg[:, 0])  # the capsule lies along its body's x
        ids, geoms = self._path_mocap, self._path_geom
        d.mocap_pos[ids[:n], :2], d.mocap_pos[ids[:n], 2] = mid, 0.0
        d.mocap_quat[ids[:n]] = np.column_stack([np.cos(yaw / 2), np.zeros(n), np.zeros(n), np.sin(yaw / 2)])
        m.geom_size[geoms[:n], 1] = np.maximum(length / 2, 1e-6)
        age = 1.0 - idx[1:] / max(t, 1)
        m.geom_rgba[geoms[:n], 3] = np.where(length > 1e-9, 0.95 * (1.0 - 0.7 * age), 0.0)
        m.geom_rgba[geoms[n:], 3] = 0.0
        d.mocap_pos[ids[n:]] = (0.0, 0.0, -1.0)

    def render(self, ride: Ride, t: int, label: str = "") -> np.ndarray:
        """(height, width, 3) uint8 frame of `ride` after `t` control steps."""
        t = int(t)
        self.pose(ride, t)
        self.renderer.update_scene(self.data, camera=self.camera, scene_option=self._option)
        img = self.renderer.render()
        if self.overlay:
            img = draw_overlay(img, overlay_lines(ride, t, label))
        return img


def overlay_lines(ride: Ride, t: int, label: str = "") -> list[str]:
    dist = float(np.hypot(*(ride.goal - np.array([ride.xf[t], ride.yf[t]]))))
    lines = [label] if label else []
    return lines + [f"t {t * ride.dt:.2f} s (step {t}/{ride.steps})", f"reward {float(np.sum(ride.reward[:t])):.2f}",
                    f"roll {np.degrees(ride.omega[t]):+.1f} deg  steer {np.degrees(ride.theta[t]):+.1f} deg",
                    f"goal {dist:.1f} m"]


def frame_steps(steps: int, fps: float, dt: float) -> np.ndarray:
    """Control steps shown: every 1 / (fps dt) steps (real time), the last one included."""
    stride = max(1, int(round(1.0 / (fps * dt))))
    return np.unique(np.r_[np.arange(0, steps + 1, stride), steps])


def write_video(train: Any, params: Any, out: str | Path, *, episodes: int = 4, seed: int = 0,
                camera: str = "follow", width: int = 640, height: int = 480, fps: float = 25.0,
                layout: str = "grid", poster: str | Path | None = None, hold: int = 0,
                progress: bool = True) -> dict:
    """Ride `episodes` rides (drawn from `seed`) with one seed's `params` and write them as
    a video (mp4, or GIF for a .gif name) in real time at `fps`; `poster`: the last frame.
    Returns {video, poster, frames, fps, episodes}."""
    from mbptt_mjx.render import video

    if episodes < 1 or hold < 0 or not fps > 0:
        raise ValueError("episodes and fps must be positive, hold >= 0")
    tw, th = video.tile_size(layout, episodes, width, height)
    video.check_writable(out)
    if poster is not None:
        video.check_writable(poster)
    body = train.env.body
    spec = body.spec if is_physical(body) else bicycle_spec(train.env.params)
    with BicycleScene(tw, th, camera, bike_spec=spec) as scene:
        rides = rollout_rides(train, params, episodes, seed)
        times = frame_steps(rides[0].steps, fps, rides[0].dt)
        times = np.concatenate([times, np.full(hold, times[-1])])
        label = (lambda i: f"ride {i + 1}") if episodes > 1 else (lambda i: "")

        def tile(i: int, t: float) -> np.ndarray:
            return scene.render(rides[i], int(t), label(i))

        return video.render_episodes(out, tile, episodes, times, layout=layout, width=width, height=height,
                                     fps=fps, poster=poster, progress=progress)
