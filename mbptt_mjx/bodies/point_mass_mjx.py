"""The organism as an MJX point mass (`models/organism.xml`), differentiable through `mjx.step`.

Physical reinterpretation of the thesis's motion law (eq. 4.3)
``v = v_max tanh(|a|) a / (|a| + 1e-6)``, ``p += v``:

* the body is a point mass (1 kg) on two horizontal slide joints ``x``, ``y``
  in a viscous medium: each joint has damping ``kv`` (drag ``-kv qvel``);
* each joint has a force actuator ``vx``, ``vy`` pushing with ``kv ctrl``, so
  the net force is ``kv (ctrl - qvel)``: a velocity servo whose command
  ``ctrl`` is the speed the body settles at (time constant ``m / kv``);
* actor output -> actuator command: ``ctrl = v_max tanh(|a|) a / (|a| + 1e-6)``
  (the thesis's velocity, :func:`~mbptt_mjx.bodies.point_mass.thesis_velocity`), in m/s,
  held for one control period of 1 s (``custom/control_period``), i.e.
  ``substeps`` calls of ``mjx.step`` with ``timestep = control_period / substeps``;
* the Euler integrator integrates joint damping implicitly, so the drag is
  stable for any ``kv * timestep``.

With the default *stiff* drive (kv = 100 N s/m, time constant m/kv = 0.01 s)
the velocity reaches the command within the control step and the body moves
``ctrl * control_period`` per step, up to a lag of about ``(m/kv) |Δctrl|``
(at most 0.004 m per change of command; the lag does not accumulate). One
physics step per control step does not resolve the 0.01 s transient but
moves the body as the continuous dynamics do to within 1e-4 m a step
(``test_one_substep_matches_the_resolved_dynamics``). A *soft* drive (small
kv, e.g. :meth:`MJXPointMassBody.soft`) has momentum: it reaches a speed only after a
few time constants and overshoots when the command turns.

The carried body state is the minimal :class:`MJXState` (qpos, qvel): every
``mjx.step`` starts from a template ``mjx.Data`` with these two fields (and
``ctrl``) replaced, so no derived quantity is carried through the scan and the
backward pass stores the least. By default each step also runs from
qpos = 0 and adds its displacement (``translation_invariant``; exact for this
model, checked at construction), so the kinematics are compile-time
constants and gradients cost about 3.5x less. Nothing collides (contype = conaffinity = 0),
so MJX has no contacts and the constraint solver never runs.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco

from mbptt_mjx.bodies import mjx_device
from mbptt_mjx.bodies.mjx_device import mjx
from mbptt_mjx.bodies.point_mass import thesis_velocity

def _model_path(name: str) -> Path:
    """models/NAME in a source checkout (editable install), else the copy a wheel
    installs under <prefix>/share/mbptt_mjx/models."""
    here = Path(__file__).resolve().parents[2] / "models" / name
    return here if here.exists() else Path(sys.prefix) / "share" / "mbptt_mjx" / "models" / name


MODEL_PATH = _model_path("organism.xml")
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


class MJXState(NamedTuple):
    """The organism body's state: all that `mjx.step` needs from one step to the next."""

    qpos: jax.Array  # (2,) joint positions x, y = position on the plane (m)
    qvel: jax.Array  # (2,) joint velocities (m/s)


def _numeric(m: mujoco.MjModel, name: str) -> float:
    return float(m.numeric(name).data[0])


def _index(adr: list[int], size: int) -> jax.Array | None:
    """Index array for addresses `adr` into a vector of `size`; None when they are all of it, in order."""
    return None if adr == list(range(size)) else jnp.asarray(adr)


def _put(full: jax.Array, idx: jax.Array | None, value: jax.Array) -> jax.Array:
    return value.astype(full.dtype) if idx is None else full.at[idx].set(value)


def _position_dependence(m: mujoco.MjModel) -> str:
    """Why the dynamics of `m` would depend on qpos ('' if they do not).

    Slide joints only (constant mass matrix), no springs, limits, equality
    constraints, tendons, contacts, or actuators whose force depends on the
    joint position. Gravity is a constant force on slide joints, so it may stay.
    """
    if any(t != mujoco.mjtJoint.mjJNT_SLIDE for t in m.jnt_type):
        return "the model has joints that are not slide joints"
    if (m.jnt_stiffness != 0).any():
        return "a joint has stiffness"
    if m.jnt_limited.any():
        return "a joint has limits"
    if m.neq or m.ntendon:
        return "the model has equality constraints or tendons"
    contacts = not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    if contacts and ((m.geom_contype != 0) | (m.geom_conaffinity != 0)).any():
        return "some geoms can collide"
    if (m.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT).any():
        return "an actuator does not act on a joint"
    if (m.actuator_biasprm[:, 1] != 0).any() or (m.actuator_gainprm[:, 1] != 0).any():
        return "an actuator force depends on the joint position"
    return ""


def scene_model(m: mujoco.MjModel, food_xy, trail_xy=()) -> mujoco.MjModel:
    """A copy of `m` for rendering: the food disc at `food_xy`, the trail markers
    at the last positions of `trail_xy` ((n, 2); unused markers stay hidden below
    the floor). Visual only: the physics model is untouched."""
    import copy

    import numpy as np

    m = copy.deepcopy(m)
    m.geom_pos[m.geom("food").id, :2] = np.asarray(food_xy, float)[:2]
    markers = [i for i in range(m.ngeom) if m.geom(i).name.startswith("trail")]
    trail = np.asarray(trail_xy, float).reshape(-1, 2)[-len(markers):]
    for gid, xy in zip(markers, trail):
        m.geom_pos[gid] = (xy[0], xy[1], 0.03)
    return m


UNROLL_SUBSTEPS = 4  # up to this many substeps per control step are unrolled (more: a scan)


class MJXPointMassBody:
    """Point-mass organism body on MJX (see module docstring); the OrganismEnv body protocol.

    Every keyword left as None takes the XML's value. `kv`: drive gain and drag (N s/m);
    `mass` (kg); `substeps`: `mjx.step` calls per control step; `integrator`:
    "euler" (the XML's; joint damping implicit), "implicitfast" (the same step here)
    or "rk4" (explicit: needs kv * timestep / mass < 2.5);
    `translation_invariant`: step from the origin and add the displacement
    (exact for this model, see `physics_step`; 3x cheaper gradients); None:
    whenever the model allows it.

    `kv` sets both the actuators' gain and the joints' damping: equal, they
    make ctrl the terminal velocity, and a model where they differ is refused.
    """

    name = "mjx"
    action_size = 2

    def __init__(
        self,
        *,
        kv: float | None = None,
        mass: float | None = None,
        substeps: int | None = None,
        integrator: str | None = None,
        max_speed: float | None = None,
        translation_invariant: bool | None = None,
        model_path: str | Path = MODEL_PATH,
    ):
        m = mujoco.MjModel.from_xml_path(str(model_path))
        self.control_period = _numeric(m, "control_period")
        self.substeps = int(substeps if substeps is not None else _numeric(m, "substeps"))
        if self.substeps <= 0:
            raise ValueError(f"substeps must be a positive integer, got {self.substeps}")
        self.max_speed = float(max_speed if max_speed is not None else _numeric(m, "max_speed"))
        m.opt.timestep = self.control_period / self.substeps
        for a in ("vx", "vy"):  # |v| <= max_speed: the range never clips a command
            m.actuator_ctrlrange[m.actuator(a).id] = (-self.max_speed, self.max_speed)
        if integrator is not None:
            if integrator not in INTEGRATORS:
                raise ValueError(f"unknown integrator {integrator!r}; choose one of {', '.join(INTEGRATORS)}")
            m.opt.integrator = INTEGRATORS[integrator]
        # Addresses by name, once.
        self.qpos_adr = [int(m.jnt_qposadr[m.joint(j).id]) for j in ("x", "y")]
        self.dof_adr = [int(m.jnt_dofadr[m.joint(j).id]) for j in ("x", "y")]
        self.act_ids = [m.actuator(a).id for a in ("vx", "vy")]
        body_id = m.body("organism").id
        if kv is not None:
            if not kv > 0:
                raise ValueError(f"kv must be positive, got {kv}")
            m.actuator_gainprm[self.act_ids, 0] = kv
            m.dof_damping[self.dof_adr] = kv
        if mass is not None:
            if not mass > 0:
                raise ValueError(f"mass must be positive, got {mass}")
            m.body_mass[body_id] = mass
        gains, damping = m.actuator_gainprm[self.act_ids, 0], m.dof_damping[self.dof_adr]
        if not (gains == gains[0]).all() or not (damping == gains[0]).all():
            raise ValueError(f"the drive needs one kv: actuator gains {gains.tolist()} and joint damping "
                             f"{damping.tolist()} must all be equal (then ctrl is the terminal velocity)")
        self.kv = float(gains[0])
        self.mass = float(m.body_mass[body_id])
        self.integrator = mujoco.mjtIntegrator(m.opt.integrator).name[len("mjINT_"):].lower()
        if self.integrator == "rk4" and self.kv * m.opt.timestep / self.mass > 2.5:
            # RK4 is stable on -lambda h for lambda h < 2.78; euler/implicitfast take the drag implicitly.
            raise ValueError(f"rk4 integrates the drag explicitly and is unstable at kv * timestep / mass = "
                             f"{self.kv * m.opt.timestep / self.mass:g} (needs < 2.5): use more substeps, "
                             f"or the euler or implicitfast integrator")
        self.mj_model = m  # CPU model, for rendering and checks
        self.model, self._data0 = mjx_device.put(m)  # the template's derived fields are recomputed each step
        self._qpos_idx = _index(self.qpos_adr, m.nq)
        self._dof_idx = _index(self.dof_adr, m.nv)
        self._act_idx = _index(self.act_ids, m.nu)
        reason = _position_dependence(m)
        if translation_invariant and reason:
            raise ValueError(f"translation_invariant needs dynamics that ignore qpos, but {reason}")
        self.translation_invariant = not reason if translation_invariant is None else translation_invariant

    @classmethod
    def soft(cls, **kwargs) -> "MJXPointMassBody":
        """A soft drive (time constant 0.5 s, half a control step) resolved by 10 substeps."""
        return cls(**{"kv": 2.0, "substeps": 10, **kwargs})

    @property
    def time_constant(self) -> float:
        """The drive's time constant m / kv (s)."""
        return self.mass / self.kv

    # ---- body protocol ------------------------------------------------------
    def init(self, pos: jax.Array) -> MJXState:
        pos = jnp.asarray(pos, self._data0.qpos.dtype)
        return MJXState(pos, jnp.zeros_like(pos))

    def command(self, action: jax.Array) -> jax.Array:
        """Actor output (2,) -> drive commands, the target velocities (vx, vy): the thesis's v (eq. 4.3a)."""
        return thesis_velocity(action, self.max_speed)

    def physics_step(self, state: MJXState, ctrl: jax.Array) -> MJXState:
        """One `mjx.step` from (qpos, qvel) under actuator controls `ctrl` (vx, vy).

        Translation-invariant mode: the step runs from the origin and its
        displacement is added to `state.qpos`. For this model (slide joints
        only, no position-dependent force; checked in `__init__`) that is the
        same step, and d(qpos')/d(qpos) = I exactly, so the backward pass skips
        the kinematics, which do not influence the forces anyway. The velocity
        and control derivatives still flow through `mjx.step`.
        """
        d0 = self._data0
        qpos0 = jnp.zeros_like(state.qpos) if self.translation_invariant else state.qpos
        d = d0.replace(qpos=_put(d0.qpos, self._qpos_idx, qpos0), qvel=_put(d0.qvel, self._dof_idx, state.qvel),
                       ctrl=_put(d0.ctrl, self._act_idx, ctrl))
        d = mjx.step(self.model, d)
        qpos = d.qpos if self._qpos_idx is None else d.qpos[self._qpos_idx]
        qvel = d.qvel if self._dof_idx is None else d.qvel[self._dof_idx]
        return MJXState(state.qpos + qpos if self.translation_invariant else qpos, qvel)

    def step(self, state: MJXState, action: jax.Array) -> MJXState:
        ctrl = self.command(action)
        sub = self.physics_step
        if self.substeps <= UNROLL_SUBSTEPS:
            # Unrolled: no nested loop per control step. On an H200 at batch 1,000 this
            # made a training iteration 15% faster at the same compile time; no change on a CPU.
            for _ in range(self.substeps):
                state = sub(state, ctrl)
            return state
        state, _ = jax.lax.scan(lambda s, _: (sub(s, ctrl), None), state, None, length=self.substeps)
        return state

    def position(self, state: MJXState) -> jax.Array:
        return state.qpos
