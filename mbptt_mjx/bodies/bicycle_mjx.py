"""The MJCF bicycle (:mod:`.bicycle_mjcf`) as a body of the bicycle task, differentiable through `mjx.step`.

Bodies ``mjx-randlov`` and ``mjx-benchmark`` (:class:`MJXBicycleBody`): the
same protocol as the analytic :class:`~mbptt_mjx.bodies.randlov.RandlovBody`
(``init(bike)``, ``step(state, T, d)``, ``bike(state)``), so the task, its
rewards, penalties, termination and goals are shared unchanged.

Physics (docs/bicycle_mjx.md says how each choice was measured):

* one control step of the task (0.01 s) is ``substeps`` calls of `mjx.step`
  (default 2, timestep 5 ms; the contacts' time constant is then 2 timesteps,
  10 ms, the stiffest MuJoCo allows at that step);
* the constraint solver runs ``solver_iterations = 1`` Newton iteration, warm
  started from the previous step's accelerations (``qacc_warmstart`` is part
  of the carried state), with ``ls_iterations = 1`` step of its line search.
  MJX's solver loop is reverse-differentiable only with one iteration; from
  settled rolling one Newton iteration with one line-search step is the
  converged solve (300 control steps under a torque and a lean equal CPU
  MuJoCo at 100 iterations and 50 line-search steps to 1e-9 in float64:
  ``test_one_newton_iteration_is_the_converged_solve``). The line search is a
  loop in MJX (a scan over ``ls_iterations``): one step instead of four rides
  the task's rides the same (to 1e-12: ``test_one_line_search_step_rides_as_four``;
  under the full torque flipped every 0.2 s a step's velocities move by up to
  1e-4 rad/s, docs/bicycle_mjx.md) and leaves its gradient less to store;
* the substeps of a control step are unrolled, not looped: a loop stacks
  every substep's intermediates for the backward pass. With both, a gradient
  step costs 4.1x a forward step at 1,000 rides on one H100, against 9.3x
  with the loops (docs/bicycle_mjx.md, "The gradient at 4x a forward step");
* the handlebar torque T drives the steering motor (N m); the lean d is the
  target of the rider's slide servo, moved linearly from the last target to
  the new one over the substeps of the control step. The rider's servo is
  softened from the linearisation model's 300 rad/s to ``lean_rate``
  (30 rad/s, critically damped): the task's +-2 cm commands can flip every
  10 ms, and at 300 rad/s such a jump pushes the frame with kilonewtons
  (docs/bicycle_mjx.md: a 2 cm step of that servo lifts a wheel);
* the rear-wheel drive holds the forward speed (its target set once on a
  settled ride, :func:`~mbptt_mjx.bodies.bicycle_linear.settle`).

State mapping (the task's :class:`~mbptt_mjx.bodies.randlov.BikeState` view,
the analytic model's conventions): the bicycle rides on the world's x-y
plane, heading psi measured from +y counter-clockwise (forward =
(-sin psi, cos psi)); omega is the roll of the rear frame, positive leaning
left; theta the steering hinge's angle, positive steering left; (x_b, y_b)
and (x_f, y_f) the tyres' ground contact points; omega_ddot the change of
omega_dot over the last control step divided by its length.

Every step runs with the rear frame moved to x = y = 0 and the displacement
added back (the dynamics on a flat plane do not depend on where the bicycle
is; this keeps float32 precise on the 1 km task).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mbptt_mjx.bodies import bicycle_mjcf as mjcf_bike
from mbptt_mjx.bodies import mjx_device
from mbptt_mjx.bodies.mjx_device import mjx
from mbptt_mjx.bodies.randlov import BikeState, heading
from mbptt_mjx.env import safe_norm

PARAMETER_SETS = mjcf_bike.PARAMETER_SETS
CONTROL_DT = 0.01  # s, the task's control step (Randløv's dt)
FALLEN_LIMIT = math.pi / 4  # rad of roll: past this the bicycle has fallen and lies still
# Rides one compiled call may step at once on the CPU backend: with jaxlib 0.10.2, a vmapped batch of 600 or
# more rides of this body never returns from XLA's CPU runtime (every thread idle in block_until_ready; 512
# runs; docs/bicycle_mjx.md "Known problems"). The GPU has no such limit.
MAX_CPU_RIDES = 512


class MJXBikeState(NamedTuple):
    """All that `mjx.step` needs from one control step to the next, and the lean target."""

    qpos: jax.Array  # (nq,) free joint (x, y, z, quaternion), lean, rear wheel, steer, front wheel
    qvel: jax.Array  # (nv,)
    warmstart: jax.Array  # (nv,) the solver's warm start (the last accelerations)
    lean: jax.Array  # () m, the rider's slide target at the end of the last control step
    omega_ddot: jax.Array  # () rad/s^2 over the last control step


def _quat_mul(a, b):
    w1, x1, y1, z1 = a[0], a[1], a[2], a[3]
    w2, x2, y2, z2 = b[0], b[1], b[2], b[3]
    return jnp.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _quat_mat(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
    ])


def _axis_quat(axis, angle):
    axis = jnp.asarray(axis)
    return jnp.concatenate([jnp.cos(angle / 2)[None], jnp.sin(angle / 2) * axis])


def _rodrigues(axis, angle, v):
    """v rotated by `angle` about the unit `axis`."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return v * c + jnp.cross(axis, v) * s + axis * jnp.dot(axis, v) * (1 - c)


def _contact_point(centre, axle, radius):
    """Lowest point of a thin wheel of `radius` at `centre` with unit `axle` (the ground contact)."""
    down = jnp.array([0.0, 0.0, -1.0], centre.dtype)
    in_plane = down - jnp.dot(down, axle) * axle
    return centre + radius * in_plane / jnp.sqrt(jnp.sum(in_plane ** 2) + 1e-12)


@jax.custom_vjp
def finite_cotangent(x):
    """Identity whose backward pass zeroes its cotangent wholesale when any part of it is not finite.

    The backward pass through a bicycle that is falling hard (tyres skidding and lifting, the steering
    hitting its stops) can produce inf/NaN in MJX's contact derivatives, in float32 and float64 alike,
    while the forward ride is finite. Applied to a control step's inputs, it cuts such a ride's gradient
    at that step (as truncated BPTT would) instead of letting one NaN poison the whole batch's update."""
    return x


def _fc_fwd(x):
    return x, None


def _fc_bwd(_, g):
    leaves = jax.tree_util.tree_leaves(g)
    ok = jnp.all(jnp.stack([jnp.all(jnp.isfinite(t)) for t in leaves]))
    return (jax.tree_util.tree_map(lambda t: jnp.where(ok, t, jnp.zeros_like(t)), g),)


finite_cotangent.defvjp(_fc_fwd, _fc_bwd)


class MJXBicycleBody:
    """The MJCF bicycle on MJX as a bicycle-task body (module docstring).

    ``max_cpu_rides``: at most this many rides per compiled call on the CPU (:data:`MAX_CPU_RIDES`).

    `params`: "randlov" or "benchmark" (:func:`~mbptt_mjx.bodies.bicycle_mjcf.spec`);
    `speed`: forward speed (m/s; default: the parameter set's: 10 km/h for
    randlov, 5 m/s for benchmark); `substeps`: `mjx.step` calls per 0.01 s
    control step; `solver_iterations`, `ls_iterations`: MJX's Newton solver and its
    line search (1 iteration: reverse-differentiable; 1 step: the task's rides as 4 steps ride
    them, a cheaper gradient); `lean_rate`: the rider servo's
    natural frequency (rad/s; None: the model's 300); `contact_timeconst`: the tyre
    contacts' time constant (s, solref[0], critically damped; None: 2 timesteps, the
    stiffest MuJoCo allows). Stiff contacts make the gradient of a long ride explode
    (docs/bicycle_mjx.md, "Why BPTT through the MJX bicycle is hard"); 0.02 s,
    MuJoCo's default, keeps it bounded.
    """

    max_cpu_rides = MAX_CPU_RIDES

    def __init__(self, params: str = "randlov", *, speed: float | None = None, substeps: int = 2,
                 solver_iterations: int = 1, ls_iterations: int = 1, lean_rate: float | None = 30.0,
                 contact_timeconst: float | None = None):
        import mujoco

        from mbptt_mjx.bodies import bicycle_linear

        if params not in PARAMETER_SETS:
            raise ValueError(f"unknown bicycle parameter set {params!r}; choose one of {', '.join(PARAMETER_SETS)}")
        if not isinstance(substeps, int) or substeps <= 0:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        if not isinstance(solver_iterations, int) or solver_iterations <= 0:
            raise ValueError(f"solver_iterations must be a positive integer, got {solver_iterations!r}")
        if not isinstance(ls_iterations, int) or ls_iterations <= 0:
            raise ValueError(f"ls_iterations must be a positive integer, got {ls_iterations!r}")
        if lean_rate is not None and not (lean_rate > 0 and math.isfinite(lean_rate)):
            raise ValueError(f"lean_rate must be a positive number (rad/s) or None, got {lean_rate!r}")
        spec = mjcf_bike.spec(params)
        self.speed = float(spec.speed if speed is None else speed)
        if not (0 < self.speed <= 20):
            raise ValueError(f"speed must be in (0, 20] m/s, got {speed!r}")
        dt = CONTROL_DT / substeps
        stiffest = max(0.002, 2 * dt)
        if contact_timeconst is not None and not (stiffest <= contact_timeconst <= 1.0):
            raise ValueError(f"contact time constant must be between {stiffest:g} s (2 timesteps of "
                             f"{dt:g} s: MuJoCo stiffens no further) and 1 s, got {contact_timeconst!r}")
        self.contact_timeconst = stiffest if contact_timeconst is None else float(contact_timeconst)
        spec = spec.replace(speed=self.speed).with_contact(timestep=dt, solref=(self.contact_timeconst, 1.0))
        if lean_rate is not None:
            spec = spec.replace(lean_kp=spec.rider.mass * lean_rate ** 2, lean_kv=None)
        self.name = f"mjx-{params}"
        self.params, self.spec, self.substeps, self.lean_rate = params, spec, substeps, lean_rate
        m = mjcf_bike.model(spec)
        # settle on CPU MuJoCo at full solver iterations: the start of every ride
        d = bicycle_linear.settle(m, self.speed)
        m.opt.iterations, m.opt.ls_iterations = solver_iterations, ls_iterations
        self.mj_model = m  # CPU model (rendering, checks)
        self.model, self._data0 = mjx_device.put(m)
        dtype = self._data0.qpos.dtype
        self.ids = {a: m.actuator(a).id for a in ("steer", "lean", "drive")}
        self.qadr = {j: int(m.jnt_qposadr[m.joint(j).id]) for j in ("lean", "steer")}
        self.vadr = {j: int(m.jnt_dofadr[m.joint(j).id]) for j in ("lean", "steer")}
        self.drive_ctrl = float(d.ctrl[self.ids["drive"]])
        self.rear_radius, self.front_radius = spec.rear_radius, spec.front_radius
        # geometry of the fork in the rear frame (rear-wheel-centre origin): steer anchor, axis, front centre
        j = m.joint("steer").id
        fork_pos = np.asarray(m.body_pos[m.body("fork").id])
        self._steer_anchor = fork_pos + np.asarray(m.jnt_pos[j])
        self._steer_axis = np.asarray(m.jnt_axis[j]) / np.linalg.norm(m.jnt_axis[j])
        self._front_centre = fork_pos + np.asarray(m.body_pos[m.body("front_wheel").id])
        # the settled ride, moved so that the rear wheel centre is over the origin, heading +x
        q0 = np.array(d.qpos)
        q0[:2] = 0.0
        self._qpos0 = jnp.asarray(q0, dtype)
        self._qvel0 = jnp.asarray(d.qvel, dtype)
        self._warm0 = jnp.asarray(d.qacc_warmstart, dtype)
        rear, front = self._contacts(self._qpos0)
        self.wheelbase = float(np.linalg.norm(front[:2] - rear[:2]))

    # ---- geometry ------------------------------------------------------------
    def _fork(self, qpos):
        """(steer axis, a point of it, front wheel centre, front axle) in world coordinates, of the pose
        `qpos` (the axes unit vectors)."""
        dt = qpos.dtype
        R = _quat_mat(qpos[3:7])
        p = qpos[:3]
        axis = jnp.asarray(self._steer_axis, dt)
        anchor = jnp.asarray(self._steer_anchor, dt)
        theta = qpos[self.qadr["steer"]]
        centre = anchor + _rodrigues(axis, theta, jnp.asarray(self._front_centre, dt) - anchor)
        return R @ axis, p + R @ anchor, p + R @ centre, R @ _rodrigues(axis, theta, jnp.array([0.0, 1.0, 0.0], dt))

    def _contacts(self, qpos):
        """(rear contact, front contact) (3,) each, in world coordinates, of the pose `qpos`."""
        R = _quat_mat(qpos[3:7])
        rear = _contact_point(qpos[:3], R @ jnp.array([0.0, 1.0, 0.0], qpos.dtype), self.rear_radius)
        _, _, centre, axle = self._fork(qpos)
        return rear, _contact_point(centre, axle, self.front_radius)

    def _rolling_velocity(self, qpos, forward, omega_dot, theta_dot):
        """qvel of the pose `qpos` moving at the settled ride's velocity `forward` (its rear wheel centre's,
        rotated to the pose), rolling at `omega_dot` about the line of the tyres' contacts and steering at
        `theta_dot`, with the yaw rate at which neither tyre slips sideways.

        A steered or rolling start needs both: a bicycle that moves straight while its front wheel is
        steered by theta drags that tyre sideways at v sin(theta), and a roll about the rear wheel's centre
        instead of its contact slides the rear tyre; either gives the contacts an impulse in the first
        step (a steer of 0.02 rad at the start knocked the self-stable benchmark bicycle over within a
        second, docs/bicycle_mjx.md)."""
        R = _quat_mat(qpos[3:7])
        p = qpos[:3]
        rear, front = self._contacts(qpos)
        axis, anchor, _, axle = self._fork(qpos)
        up = jnp.array([0.0, 0.0, 1.0], qpos.dtype)
        w_roll = -omega_dot * (forward / safe_norm(forward))  # left positive = a negative rotation about the forward axis
        side = axle - jnp.dot(axle, up) * up  # the front tyre's sideways direction on the ground
        side = side / safe_norm(side)
        # the front contact as a point of the fork: rear frame (rolling at the rear contact with velocity
        # `forward`, turning at yaw rate r) plus the steering; r makes its sideways velocity zero
        fixed = forward + jnp.cross(w_roll, front - rear) + theta_dot * jnp.cross(axis, front - anchor)
        r = -jnp.dot(side, fixed) / jnp.dot(side, jnp.cross(up, front - rear))
        w = r * up + w_roll
        lin = forward + jnp.cross(w, p - rear)  # the rear wheel centre, the free joint's origin
        qvel = self._qvel0.at[:3].set(lin).at[3:6].add(R.T @ w)  # the free joint's angular velocity: body frame
        return qvel.at[self.vadr["steer"]].set(theta_dot)

    def _roll(self, qpos, qvel):
        """(omega, omega_dot): roll of the rear frame (left positive) and its rate."""
        R = _quat_mat(qpos[3:7])
        f = R[:, 0]
        fh = jnp.stack([f[0], f[1], jnp.zeros_like(f[0])])
        fh = fh / jnp.sqrt(jnp.sum(fh ** 2) + 1e-12)
        left = jnp.stack([-fh[1], fh[0], jnp.zeros_like(fh[0])])
        up = R[:, 2]
        omega = jnp.arctan2(jnp.dot(up, left), up[2])
        omega_dot = -jnp.dot(R @ qvel[3:6], fh)  # the free joint's angular velocity is in the body frame
        return omega, omega_dot

    # ---- body protocol ---------------------------------------------------------
    def init(self, bike: BikeState) -> MJXBikeState:
        """The settled ride placed at the analytic start `bike`: rear tyre at (x_b, y_b), heading psi, then
        rolled by omega about the line of the tyres' contacts and steered by theta, with the rates
        omega_dot and theta_dot (the front tyre's position follows from the model's geometry)."""
        dt = self._qpos0.dtype
        q, v = self._qpos0, self._qvel0
        yaw = jnp.asarray(bike.psi, dt) + jnp.pi / 2  # the model heads +x; psi = 0 heads +y
        zq = _axis_quat(jnp.array([0.0, 0.0, 1.0], dt), yaw)
        Rz = _quat_mat(zq)
        # roll by omega (left positive = a negative rotation about the forward axis) about the ground line
        omega = jnp.asarray(bike.omega, dt)
        xq = _axis_quat(jnp.array([1.0, 0.0, 0.0], dt), -omega)
        Rx = _quat_mat(xq)
        centre = Rx @ q[:3]  # about the x axis through the origin's ground point (rear contact at (0, 0, 0))
        pos = Rz @ centre + jnp.stack([jnp.asarray(bike.xb, dt), jnp.asarray(bike.yb, dt), jnp.zeros((), dt)])
        quat = _quat_mul(zq, _quat_mul(xq, q[3:7]))
        qpos = q.at[:3].set(pos).at[3:7].set(quat)
        qpos = qpos.at[self.qadr["steer"]].set(jnp.asarray(bike.theta, dt))
        qvel = self._rolling_velocity(qpos, Rz @ (Rx @ v[:3]), jnp.asarray(bike.omega_dot, dt),
                                      jnp.asarray(bike.theta_dot, dt))
        return MJXBikeState(qpos, qvel, self._warm0, jnp.zeros((), dt), jnp.zeros((), dt))

    def physics_step(self, s: MJXBikeState, torque, lean) -> MJXBikeState:
        """One `mjx.step` under steering torque `torque` and lean servo target `lean`, from x = y = 0."""
        d0 = self._data0
        ctrl = (d0.ctrl.at[self.ids["steer"]].set(torque).at[self.ids["lean"]].set(lean)
                .at[self.ids["drive"]].set(self.drive_ctrl))
        xy = s.qpos[:2]
        d = d0.replace(qpos=s.qpos.at[:2].set(0.0), qvel=s.qvel, qacc_warmstart=s.warmstart, ctrl=ctrl)
        d = mjx.step(self.model, d)
        return s._replace(qpos=d.qpos.at[:2].add(xy), qvel=d.qvel, warmstart=d.qacc_warmstart)

    def step(self, s: MJXBikeState, torque, lean) -> MJXBikeState:
        """One control step. A bicycle rolled past FALLEN_LIMIT lies still: it is not integrated any more,
        and the physics is fed the settled upright ride instead, so that no gradient passes through a
        bicycle lying on its side (whose contacts give non-finite derivatives). The step's inputs pass
        through :func:`finite_cotangent`: a ride whose backward pass turns non-finite is cut there."""
        s, torque, lean = finite_cotangent((s, jnp.asarray(torque, s.qpos.dtype), jnp.asarray(lean, s.qpos.dtype)))
        omega0, omega_dot0 = self._roll(s.qpos, s.qvel)
        fallen = jnp.abs(omega0) > FALLEN_LIMIT
        # every input of the physics is masked with a select, so that nothing of its backward pass at the
        # substitute state (not even 0 * inf) reaches the fallen ride's state or actions
        zero = jnp.zeros_like(torque)
        safe = jax.tree_util.tree_map(lambda a, b: jnp.where(fallen, b, a), s,
                                      s._replace(qpos=self._qpos0, qvel=self._qvel0, warmstart=self._warm0, lean=zero))
        torque_in, lean_in = jnp.where(fallen, zero, torque), jnp.where(fallen, zero, lean)
        n = self.substeps

        new = safe
        for k in range(n):  # unrolled (module docstring): a loop would stack each substep's intermediates
            new = self.physics_step(new, torque_in, safe.lean + (lean_in - safe.lean) * ((k + 1) / n))
        _, omega_dot1 = self._roll(new.qpos, new.qvel)
        new = new._replace(lean=lean, omega_ddot=(omega_dot1 - omega_dot0) / CONTROL_DT)
        still = s._replace(qvel=jnp.zeros_like(s.qvel), omega_ddot=jnp.zeros_like(s.omega_ddot))
        return jax.tree_util.tree_map(lambda a, b: jnp.where(fallen, a, b), still, new)

    def bike(self, s: MJXBikeState) -> BikeState:
        rear, front = self._contacts(s.qpos)
        omega, omega_dot = self._roll(s.qpos, s.qvel)
        xb, yb, xf, yf = rear[0], rear[1], front[0], front[1]
        return BikeState(omega, omega_dot, s.omega_ddot, s.qpos[self.qadr["steer"]],
                         s.qvel[self.vadr["steer"]], xf, yf, xb, yb, heading(xf, yf, xb, yb))
