"""The bicycle experiment (thesis ch. 4.3): one typed config -> env (task + body) and actor.

Bodies are looked up by name: "analytic" (:class:`~mbptt_mjx.bodies.randlov.RandlovBody`,
the Randløv equations), "mjx-randlov" and "mjx-benchmark"
(:class:`~mbptt_mjx.bodies.bicycle_mjx.MJXBicycleBody`, the MJCF bicycle on MJX
with Randløv's or the Whipple benchmark's parameters). The task is the same
for all three; for an MJX body the task's speed and wheelbase (progress ratio,
randomised starts) are the body's.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp

from mbptt_mjx.bodies import randlov as phys
from mbptt_mjx.learn.rollout import rollout, survival
from mbptt_mjx.memory import CELLS, check_memory, with_memory
from mbptt_mjx.policy import ActorConfig
from mbptt_mjx.tasks.bicycle import BicycleEnv, BicycleTaskConfig

BODIES = ("analytic", "mjx-randlov", "mjx-benchmark")

# the thesis's actor: 2 x 24 tanh, dense shortcuts, tanh outputs, N(0, 0.001) weights
THESIS_ACTOR = ActorConfig(hidden=(24, 24), output_activation="tanh", shortcuts=True, init_std=0.001)


@dataclasses.dataclass(frozen=True)
class BicycleConfig:
    body: str = "analytic"  # one of BODIES
    task: BicycleTaskConfig = BicycleTaskConfig()
    actor: ActorConfig = THESIS_ACTOR
    contact_timeconst: float | None = None  # MJX bodies: the tyre contacts' time constant (s); None: the stiffest, 2 timesteps (10 ms)
    speed: float | None = None  # MJX bodies: the forward speed the drive holds (m/s); None: the parameter set's
    memory: str = dataclasses.field(default="none", metadata={"choices": tuple(CELLS)})  # memory cell inside the env step (memory.with_memory), on any body; none: the thesis's memoryless bicycle
    memory_nodes: int = 20  # m, memory nodes (with a memory cell)

    def __post_init__(self):
        if self.body not in BODIES:
            raise ValueError(f"unknown body {self.body!r}; choose one of {', '.join(BODIES)}")
        check_memory(self.memory, self.memory_nodes)
        if self.contact_timeconst is not None and self.body == "analytic":
            raise ValueError(f"the analytic body has no tyre contacts: a contact time constant "
                             f"({self.contact_timeconst!r} s) needs an MJX body ({', '.join(BODIES[1:])})")
        if self.speed is not None and self.body == "analytic":
            raise ValueError(f"the analytic body rides at Randløv's 10 km/h: a forward speed ({self.speed!r} m/s) "
                             f"needs an MJX body ({', '.join(BODIES[1:])})")

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["task"]["penalties"] = list(self.task.penalties)
        d["actor"]["hidden"] = list(self.actor.hidden)
        return d

    @classmethod
    def from_json(cls, d: dict) -> "BicycleConfig":
        d = dict(d)
        if "model" in d:  # checkpoints written before the body option was called --body
            d["body"] = d.pop("model")
        t = dict(d["task"])
        t["penalties"] = tuple(t["penalties"])
        d["task"] = BicycleTaskConfig(**t)
        a = dict(d["actor"])
        a["hidden"] = tuple(a["hidden"])
        d["actor"] = ActorConfig(**a)
        return cls(**d)


def make_body(name: str, cfg: BicycleTaskConfig = BicycleTaskConfig(),
              params: phys.BicycleParams = phys.BicycleParams(), contact_timeconst: float | None = None,
              speed: float | None = None) -> Any:
    """The body `name`. The analytic body takes the task's physics options (wheelbase, chord, clip_omega);
    an MJX body has none of them (its bicycle is a rigid-body model: a fallen bicycle lies on the ground),
    but takes its tyre contacts' time constant and its forward speed (`MJXBicycleBody`'s
    `contact_timeconst` and `speed`; None: the parameter set's)."""
    if name == "analytic":
        return phys.RandlovBody(params, wheelbase=cfg.wheelbase, chord=cfg.chord, clip_omega=cfg.clip_omega)
    if name in ("mjx-randlov", "mjx-benchmark"):
        return _mjx_body(name.removeprefix("mjx-"), bool(jax.config.jax_enable_x64), contact_timeconst, speed)
    raise ValueError(f"unknown body {name!r}; choose one of {', '.join(BODIES)}")


@functools.lru_cache(maxsize=None)
def _mjx_body(params: str, x64: bool, contact_timeconst: float | None, speed: float | None):
    # one body per set-up (building settles a ride)
    from mbptt_mjx.bodies.bicycle_mjx import MJXBicycleBody

    return MJXBicycleBody(params, contact_timeconst=contact_timeconst, speed=speed)


def task_params(body: Any, params: phys.BicycleParams = phys.BicycleParams()) -> phys.BicycleParams:
    """The task's constants for `body`: an MJX body's forward speed and wheelbase replace Randløv's."""
    if getattr(body, "speed", None) is None:
        return params
    return params._replace(v=body.speed, l=body.wheelbase)


def max_rides(body: Any) -> int | None:
    """Rides one compiled call may step at once with `body` on this backend (None: no limit): an MJX
    body's ``max_cpu_rides`` on the CPU (XLA's CPU runtime hangs on larger batches of it)."""
    limit = getattr(body, "max_cpu_rides", None)
    return limit if limit is not None and jax.default_backend() == "cpu" else None


def check_rides(body: Any, rides: int, what: str) -> None:
    """ValueError naming `what` if `rides` rides at once exceed :func:`max_rides` of `body`."""
    limit = max_rides(body)
    if limit is not None and rides > limit:
        raise ValueError(f"{what} steps {rides} rides at once; the {body.name} body takes at most {limit} per "
                         f"compiled call on the CPU (XLA's CPU runtime hangs on larger MJX bicycle batches: "
                         f"docs/bicycle_mjx.md): use fewer, or a GPU")


def make_env(cfg: BicycleConfig, params: phys.BicycleParams = phys.BicycleParams()) -> Any:
    """The bicycle task on `cfg`'s body: a BicycleEnv or, with a memory cell, that env wrapped by
    `with_memory` (which passes the task's extras through: body, cfg, params, sample_start, reset_to)."""
    body = make_body(cfg.body, cfg.task, params, cfg.contact_timeconst, cfg.speed)
    env = BicycleEnv(body, cfg.task, task_params(body, params))
    return env if cfg.memory == "none" else with_memory(env, cfg.memory, cfg.memory_nodes)


def open_loop(body: Any, start: phys.BikeState, torque: Any, lean: Any, steps: int) -> phys.BikeState:
    """Ride `body` from `start` under constant (or (steps,)-shaped) torque and lean: the stacked
    BikeState views, (steps + 1, ...) with index 0 the start."""
    if not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    s0 = body.init(start)
    dtype = body.bike(s0).omega.dtype
    inputs = (jnp.broadcast_to(jnp.asarray(torque, dtype), (steps,)), jnp.broadcast_to(jnp.asarray(lean, dtype), (steps,)))
    return _open_loop_fn(body)(s0, inputs)


@functools.lru_cache(maxsize=16)
def _open_loop_fn(body: Any):
    """The jitted open-loop ride of `body` (one compile per body and ride length)."""
    @jax.jit
    def ride(s0, inputs):
        def one(s, tl):
            n = body.step(s, tl[0], tl[1])
            return n, body.bike(n)

        _, traj = jax.lax.scan(one, s0, inputs)
        return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), body.bike(s0), traj)

    return ride


# ---- evaluation ------------------------------------------------------------
def evaluate(env: BicycleEnv, policy: Any, params: Any, keys: jax.Array, steps: int | None = None) -> dict:
    """Per-episode outcomes of rides started by env.reset(keys[i]) (forward only).

    Returns arrays: balanced (never |omega| > pi/15), upright_steps (steps
    before that first happened), progress_ratio
    ((d_0 - d_T) / (v steps dt), at most 1), reached (front tyre within the goal
    radius at some step, before the bike ever fell), survival (steps before the episode ended), return,
    tanh_return.
    """
    steps = int(steps or env.horizon)

    def one(key):
        s0 = env.reset(key)
        final, traj = rollout(env, policy, params, s0, steps)
        return ride_outcomes(env, final, jnp.sum(traj.reward), survival(traj), steps)

    return jax.vmap(one)(keys)


def ride_outcomes(env: BicycleEnv, final: Any, ride_return: Any, survival_steps: Any, steps: int) -> dict:
    """:func:`evaluate`'s outcomes of one ride of `steps` steps that ended in state `final`, earned
    `ride_return` and lasted `survival_steps` steps."""
    bike = env.body.bike(final.body)
    d_end = jnp.sqrt(jnp.sum((final.task.goal - bike.front) ** 2))
    ridden = env.params.v * steps * env.params.dt
    return dict(balanced=final.task.balanced,
                progress_ratio=jnp.minimum((final.task.start_distance - d_end) / ridden, 1.0),
                reached=final.task.reached, survival=survival_steps, final_distance=d_end,
                upright_steps=final.task.upright_steps,
                **{"return": ride_return}, tanh_return=final.task.tanh_return)


def summarise(outcomes: dict) -> dict:
    import numpy as np

    return {
        "episodes": int(np.asarray(outcomes["balanced"]).size),
        "balanced_fraction": float(np.mean(outcomes["balanced"])),
        "mean_progress_ratio": float(np.mean(outcomes["progress_ratio"])),
        "goal_reached_fraction": float(np.mean(outcomes["reached"])),
        "mean_survival": float(np.mean(outcomes["survival"])),
        "mean_upright_steps": float(np.mean(outcomes["upright_steps"])),
        "mean_return": float(np.mean(outcomes["return"])),
        "mean_tanh_return": float(np.mean(outcomes["tanh_return"])),
    }


def linear_gains(kp: float, a: float, b: float, kd: float, goal_lean: float | None = None) -> list[float]:
    """The weights, on the task's first four observations [tanh(10 omega), tanh(omega_dot),
    tanh(theta / (pi/4)), tanh(theta_dot)], of the torque output a0 = T / 2 of the linear roll/steer
    controller T = kp (a (omega - omega_ref) + b omega_dot - theta) - kd theta_dot (small-signal: each
    tanh is linearised), which steers into a fall through a steering servo.

    With `goal_lean` g (rad) the controller also steers toward the goal: it leans into the turn,
    omega_ref = -g sin(psi_g), and a fifth weight, on the observation sin(psi_g), is returned
    (kp a g / 2). Without it (None) there are four, and omega_ref = 0."""
    import math

    weights = [kp * a / 20.0, kp * b / 2.0, -kp * math.pi / 8.0, -kd / 2.0]
    return weights if goal_lean is None else weights + [kp * a * goal_lean / 2.0]


def linear_controller_params(exp: BicycleConfig, env: BicycleEnv, gains: list[float], seed: int = 0) -> Any:
    """The experiment's actor (the thesis's: dense shortcuts, tanh outputs) holding a linear controller:
    its output layer's rows for the first len(`gains`) observations carry `gains` into the torque output
    (see :func:`linear_gains`); every other weight keeps the actor's initialisation from `seed` (the thesis
    actor's N(0, 0.001): the hidden layers start near silent). A start for BPTT (`train --init-from`)."""
    if len(gains) > env.obs_size:
        raise ValueError(f"{len(gains)} gains for {env.obs_size} observations")
    import numpy as np

    from mbptt_mjx.policy import init_actor

    if not exp.actor.shortcuts:
        raise ValueError("a linear controller needs an actor with shortcut connections (the output layer sees "
                         "the observations)")
    params = init_actor(jax.random.key(seed), exp.actor, env.obs_size, env.action_size)
    w = np.asarray(params[-1]["w"]).copy()
    w[:len(gains), 0] = gains
    params[-1] = dict(params[-1], w=jnp.asarray(w))
    return params


def default_train_config(exp: BicycleConfig | None = None):
    """Defaults for bicycle BPTT (docs/bicycle.md says how they were chosen):
    batch 100 rides, Adam, the gradient's global norm clipped (long horizons
    give rare, huge gradients once a ride falls), validation on 100 fixed rides."""
    from mbptt_mjx.learn.train import TrainConfig

    return TrainConfig(iterations=1000, batch_size=100, lr=1e-2, grad_clip=1.0, eval_every=50,
                       val_episodes=100, val_seed=20231)


# ---- analytic against MJX ----------------------------------------------------
COMPARE_BODIES = ("analytic", "mjx-randlov")


def compare_configs(exp: BicycleConfig) -> dict[str, BicycleConfig]:
    """The two bodies' configs that ride a controller trained with `exp` side by side: its task and actor
    on the analytic body and on `mjx-randlov` (with `exp`'s tyre contacts, which the analytic body has
    none of). ValueError for a run trained at another speed than Randløv's 10 km/h, which the analytic
    body cannot ride."""
    if exp.speed is not None:
        raise ValueError(f"this checkpoint was trained at {exp.speed:g} m/s (--speed); compare rides the analytic "
                         f"body and mjx-randlov at Randløv's 10 km/h: use a run trained without --speed")
    return {"analytic": dataclasses.replace(exp, body="analytic", contact_timeconst=None),
            "mujoco": dataclasses.replace(exp, body="mjx-randlov")}


def ride_metrics(a: phys.BikeState, b: phys.BikeState, dt: float) -> dict:
    """Numbers of two rides (stacked BikeState views of the same length): each one's time to fall
    (|omega| > pi/15, s, None if never), the RMS roll difference and the largest distance between the
    front tyres' paths, both over the steps before either fell."""
    import numpy as np

    fa, fb = phys.fallen_at(np.asarray(a.omega)), phys.fallen_at(np.asarray(b.omega))
    n = len(np.asarray(a.omega))
    upto = min(x for x in (fa, fb, n) if x is not None)
    upto = max(upto, 1)
    da = np.asarray(a.omega)[:upto] - np.asarray(b.omega)[:upto]
    path = np.hypot(np.asarray(a.xf)[:upto] - np.asarray(b.xf)[:upto], np.asarray(a.yf)[:upto] - np.asarray(b.yf)[:upto])
    return {"time_to_fall_s": {"analytic": None if fa is None else fa * dt, "mujoco": None if fb is None else fb * dt},
            "rms_roll_difference_rad": float(np.sqrt(np.mean(da ** 2))),
            "max_path_deviation_m": float(path.max()), "compared_steps": int(upto)}


def controlled_ride(env: BicycleEnv, policy: Any, params: Any, bike: phys.BikeState, goal: jax.Array,
                    steps: int) -> phys.BikeState:
    """The stacked BikeState views of a closed-loop ride of `policy` on `env` from (bike, goal)."""
    @jax.jit
    def ride(params):
        s0 = env.reset_to(bike, goal)
        _, traj = rollout(env, policy, params, s0, steps, record=True)
        views = jax.vmap(env.body.bike)(traj.state.body)
        return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), env.body.bike(s0.body), views)

    return ride(params)
