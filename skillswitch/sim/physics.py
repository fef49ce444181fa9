"""Batched A1 physics: N robots, PD inside the physics step, one snapshot per policy step.

Each robot owns its MjModel copy, so floor friction (and later masses or gains)
can differ per robot.  A policy step writes desired joint positions to the
position actuators and calls `mj_step(nstep=40)`: MuJoCo computes
tau = Kp (qhat - q) - Kd qdot, clamped to +-33.5 N m, at every 1 ms step.  With
an action delay set (`set_action_delay`, the deployment conditions' latency) the
PD keeps its previous targets for the first k of those steps, or gets the previous
policy step's targets; without one a step is exactly the plain one.

The RobotState is read from the model's sensor block.  MuJoCo evaluates sensors
at the start of each physics step, so after a policy step the snapshot (poses,
velocities, torques, contacts) describes the state 1 ms before the final
integration: one consistent instant, 1/40 of a policy step old.  That is far
below anything the rewards resolve, and reading it costs one array copy
instead of an extra `mj_forward`.

Robots are independent, and `mj_step` releases the GIL: a batch of several is
stepped on up to `sim_threads()` threads (one slice of the robots each), which
gives the same result bit for bit as stepping them one after the other.
"""
from __future__ import annotations

import math
import operator
import os
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import mujoco
import numpy as np
from numba import njit

from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import (
    FOOT_NAMES,
    JOINT_LOWER,
    JOINT_UPPER,
    LEGS,
    NOMINAL_POSE,
    NUM_JOINTS,
    SUBSTEPS,
    load_model,
)

# A foot is in contact when the floor pushes on it with more than this (N);
# a height test would call a foot hovering 1 mm above the floor "in contact".
FOOT_CONTACT_FORCE_N = 1.0

_SENSORS_OFF = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
# MuJoCo resets a robot whose accelerations become non-finite or huge, and only counts a warning
_UNSTABLE = int(mujoco.mjtWarning.mjWARN_BADQACC)
_UNPICKLED = ("_pool", "_ctrl", "_sensordata", "_warnings")


def sim_threads() -> int:
    """Threads a batch of robots steps on: SKILLSWITCH_SIM_THREADS, else the cores this process may use."""
    value = os.environ.get("SKILLSWITCH_SIM_THREADS")
    if value is not None:
        if not value.isdigit() or int(value) < 1:
            raise SkillswitchError(f"SKILLSWITCH_SIM_THREADS must be an integer >= 1, got {value!r}")
        return int(value)
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


class RobotState(NamedTuple):
    """What the robots look like now; every array has the batch as first axis.

    Frames: `world`; `base` (the trunk); `heading` (world rotated by the
    trunk's yaw only).  Leg order FR, FL, RR, RL.  Fields are views into one
    snapshot array and the arrays derived from it (`_derived`); `rpy` and `tilt`
    are computed when asked.  A named tuple: it is built every step, and a frozen
    dataclass, which sets each field through object.__setattr__, costs more.
    """

    base_pos: np.ndarray          # (N, 3) world
    base_quat: np.ndarray         # (N, 4) w, x, y, z; base -> world
    base_rot: np.ndarray          # (N, 3, 3) rotation base -> world (columns = base axes in world)
    lin_vel_world: np.ndarray     # (N, 3)
    ang_vel_base: np.ndarray      # (N, 3)
    joint_pos: np.ndarray         # (N, 12)
    joint_vel: np.ndarray         # (N, 12)
    joint_torque: np.ndarray      # (N, 12) actuator torque actually applied, N m
    foot_pos: np.ndarray          # (N, 4, 3) world
    foot_vel: np.ndarray          # (N, 4, 3) world
    foot_force: np.ndarray        # (N, 4) floor normal force on each foot, N
    foot_contact: np.ndarray      # (N, 4) bool
    body_contact: np.ndarray      # (N,) bool: a non-foot geom touches the floor
    base_contact: np.ndarray      # (N,) bool: the trunk, a hip or a thigh touches the floor (a fall; calves may brush it)

    gravity_base: np.ndarray      # (N, 3) unit gravity direction in the base frame: (0, 0, -1) when level
    lin_vel_heading: np.ndarray   # (N, 3) base linear velocity in the heading frame
    yaw_rate: np.ndarray          # (N,) world-frame z component of the base angular velocity, rad/s

    @property
    def num(self) -> int:
        return self.base_pos.shape[0]

    @property
    def rpy(self) -> np.ndarray:
        """(N, 3) roll, pitch, yaw (ZYX Euler angles), rad."""
        r = self.base_rot
        return np.stack((np.arctan2(r[:, 2, 1], r[:, 2, 2]),
                         -np.arcsin(np.clip(r[:, 2, 0], -1.0, 1.0)),
                         np.arctan2(r[:, 1, 0], r[:, 0, 0])), axis=-1)

    @property
    def tilt(self) -> np.ndarray:
        """(N,) angle between the trunk's z axis and world up, rad."""
        return np.arccos(np.clip(self.base_rot[:, 2, 2], -1.0, 1.0))


def _unit_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


class A1Batch:
    """N simulated A1 robots stepped together at the policy rate."""

    def __init__(self, num: int, friction: float | np.ndarray = 1.0):
        if int(num) < 1:
            raise SkillswitchError(f"number of robots must be >= 1, got {num}")
        self.num = int(num)
        self.models = [load_model() for _ in range(self.num)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        model = self.models[0]
        self._trunk_id = model.body("trunk").id
        self._trunk_mass = float(model.body_mass[self._trunk_id])
        self._trunk_inertia = model.body_inertia[self._trunk_id].copy()
        self._floor_id = model.geom("floor").id
        self._slices = {
            model.sensor(i).name: slice(model.sensor_adr[i], model.sensor_adr[i] + model.sensor_dim[i])
            for i in range(model.nsensor)
        }
        # per-joint and per-foot sensors are contiguous blocks in a1.xml
        first, last = LEGS[0], LEGS[-1]
        for key, start, stop in (
            ("joint_pos", f"q_{first}_hip", f"q_{last}_calf"),
            ("joint_vel", f"qd_{first}_hip", f"qd_{last}_calf"),
            ("joint_torque", f"tau_{first}_hip", f"tau_{last}_calf"),
            ("foot_pos", f"{first}_foot_pos", f"{last}_foot_pos"),
            ("foot_vel", f"{first}_foot_vel", f"{last}_foot_vel"),
            ("foot_force", f"{first}_foot_touch", f"{last}_foot_touch"),
            ("base_axes", "base_xaxis", "base_zaxis"),
            ("body_floor", "trunk_floor", f"{last}_calf_floor"),
            ("base_floor", "trunk_floor", f"{last}_thigh_floor"),   # a1.xml lists the calves last
        ):
            self._slices[key] = slice(self._slices[start].start, self._slices[stop].stop)
        sl = self._slices   # where `_derived` finds its sensors in the block
        self._derived_columns = (sl["base_xaxis"].start, sl["base_linvel"].start, sl["up_base"].start,
                                 sl["foot_force"].start, sl["base_floor"].start, sl["base_floor"].stop,
                                 sl["body_floor"].stop)
        # the snapshot's views of the block, all made by one call (at one robot each costs more than its floats)
        self._sensor_views = operator.itemgetter(*((_ROWS, sl[name]) for name in (
            "base_pos", "base_quat", "base_axes", "base_linvel", "base_angvel", "joint_pos", "joint_vel", "joint_torque",
            "foot_pos", "foot_vel", "foot_force")), (_ROWS, sl["ang_vel_world"].stop - 1))   # its z: the yaw rate
        self._opts = [m.opt for m in self.models]   # each access of `model.opt` builds a new wrapper
        self._bind_views()
        self._sensors = np.zeros((self.num, model.nsensordata))
        threads = min(self.num, sim_threads())
        self._slices_of_robots = [range(k, self.num, threads) for k in range(threads)]
        self._start_pool()
        self._push_force = np.zeros((self.num, 3))
        self._push_left = np.zeros(self.num, dtype=np.int64)  # physics steps of push remaining
        # action delays (`set_action_delay`); None until one is set: a step is then today's, unchanged
        self._latency = None   # (N,) physics steps each robot's PD keeps its old targets
        self._late = None      # (N,) bool: the robot's targets reach the PD one policy step late
        self._pending = None   # (N, 12) the targets a late robot's PD gets next step
        self.stand_height = self._standing_trunk_height(model)
        self.set_friction(np.arange(self.num), friction)
        for i in range(self.num):
            self._place_standing(i, None, 0.0)
        self.state = self._refresh(np.arange(self.num))

    def __getstate__(self) -> dict:   # a thread pool does not pickle, nor views into MjData; the copy makes its own
        return {k: v for k, v in self.__dict__.items() if k not in _UNPICKLED}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()
        self._start_pool()

    def _bind_views(self) -> None:
        """Numpy views of each robot's controls, sensors and warning counts: each access of
        `data.ctrl` (and the others) through the bindings builds a new array."""
        self._ctrl = [data.ctrl for data in self.datas]
        self._sensordata = [data.sensordata for data in self.datas]
        self._warnings = [data.warning.number for data in self.datas]

    def _start_pool(self) -> None:
        """One thread per slice of the robots; none for a single slice (it steps on the caller's)."""
        threads = len(self._slices_of_robots)
        self._pool = ThreadPoolExecutor(threads, thread_name_prefix="a1-sim") if threads > 1 else None

    # ------------------------------------------------------------------ setup
    @staticmethod
    def _standing_trunk_height(model: mujoco.MjModel) -> float:
        """Trunk height at which the nominal pose's lowest foot just touches the floor."""
        data = mujoco.MjData(model)
        data.qpos[2] = 0.0
        data.qpos[3] = 1.0
        data.qpos[7:] = NOMINAL_POSE
        mujoco.mj_kinematics(model, data)
        foot_z = min(data.geom(name).xpos[2] for name in FOOT_NAMES)
        return float(-foot_z + model.geom(FOOT_NAMES[0]).size[0] + 1e-3)

    def set_friction(self, idx, friction) -> None:
        """Set the floor's sliding friction coefficient for robots `idx`."""
        idx = np.atleast_1d(idx)
        values = np.broadcast_to(np.asarray(friction, dtype=float), idx.shape)
        if not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise SkillswitchError(f"floor friction must be > 0, got {values.tolist()}")
        for i, f in zip(idx, values):
            self.models[i].geom_friction[self._floor_id, 0] = f

    def friction(self) -> np.ndarray:
        return np.array([m.geom_friction[self._floor_id, 0] for m in self.models])

    def set_payload(self, idx, payload_kg) -> None:
        """Add `payload_kg` (may be negative) to the trunk mass of robots `idx`, scaling its
        inertia with it, as a load carried at the trunk's centre of mass."""
        idx = np.atleast_1d(idx)
        values = np.broadcast_to(np.asarray(payload_kg, dtype=float), idx.shape)
        nominal = self._trunk_mass
        if not np.all(np.isfinite(values)) or np.any(nominal + values <= 0.1 * nominal):
            raise SkillswitchError(f"trunk payload must leave more than 10% of the trunk's {nominal:.3f} kg, got {values.tolist()}")
        for i, extra in zip(idx, values):
            model = self.models[i]
            model.body_mass[self._trunk_id] = nominal + extra
            model.body_inertia[self._trunk_id] = self._trunk_inertia * (nominal + extra) / nominal

    def set_action_delay(self, idx, latency_steps, late) -> None:
        """From the next step on, the new joint targets of robots `idx` reach their PD `latency_steps`
        physics steps into the policy step (the PD holds the previous targets until then), and for
        those `late` one whole policy step later still (the previous step's targets arrive instead)."""
        idx = np.atleast_1d(idx)
        steps = np.broadcast_to(np.asarray(latency_steps), idx.shape)
        if steps.dtype.kind not in "iu" or np.any(steps < 0) or np.any(steps >= SUBSTEPS):
            raise SkillswitchError(f"latency must be a whole number of physics steps in [0, {SUBSTEPS - 1}], "
                                   f"got {steps.tolist()}")
        if self._latency is None:
            self._latency = np.zeros(self.num, dtype=np.int64)
            self._late = np.zeros(self.num, dtype=bool)
            self._pending = np.array([ctrl.copy() for ctrl in self._ctrl])
        self._latency[idx] = steps
        self._late[idx] = np.broadcast_to(np.asarray(late, dtype=bool), idx.shape)

    # ------------------------------------------------------------------ resets
    def _place_standing(self, i: int, rng: np.random.Generator | None, joint_noise: float) -> None:
        model, data = self.models[i], self.datas[i]
        mujoco.mj_resetData(model, data)
        q = NOMINAL_POSE.copy()
        if rng is not None and joint_noise > 0:
            q += rng.uniform(-joint_noise, joint_noise, size=NUM_JOINTS)
        data.qpos[:3] = (0.0, 0.0, self.stand_height)
        data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        data.qpos[7:] = np.clip(q, JOINT_LOWER, JOINT_UPPER)
        data.ctrl[:] = data.qpos[7:]
        self._restart_targets(i)
        mujoco.mj_forward(model, data)

    def reset_standing(self, idx, rng: np.random.Generator, joint_noise: float = 0.05) -> RobotState:
        """Put robots `idx` at the origin, standing in the nominal pose with
        uniform joint noise of +-`joint_noise` rad, at rest."""
        for i in np.atleast_1d(idx):
            self._place_standing(int(i), rng, joint_noise)
        return self._refresh(idx)

    def reset_fallen(self, idx, rng: np.random.Generator, drop_height: float = 0.5,
                     settle_s: float = 1.0, max_tries: int = 20) -> RobotState:
        """Drop robots `idx` from `drop_height` m with a uniformly random
        orientation and random joint angles (held by the PD), and let them land
        for `settle_s` s.  A landing is kept only if the robot is down: a
        non-foot part rests on the floor or the trunk is tilted past 45 deg;
        anything else (e.g. landing on its feet) is redrawn."""
        settle_steps = max(1, int(round(settle_s / self.models[0].opt.timestep)))
        cos_down = np.cos(np.deg2rad(45.0))
        body_floor = self._slices["body_floor"]
        for i in np.atleast_1d(idx):
            i = int(i)
            model, data = self.models[i], self.datas[i]
            for _ in range(max_tries):
                mujoco.mj_resetData(model, data)
                data.qpos[:3] = (0.0, 0.0, drop_height)
                data.qpos[3:7] = _unit_quaternions(rng, 1)[0]
                data.qpos[7:] = rng.uniform(JOINT_LOWER, JOINT_UPPER)
                data.ctrl[:] = data.qpos[7:]
                self._restart_targets(i)
                self._opts[i].disableflags |= _SENSORS_OFF  # nobody reads the fall itself
                mujoco.mj_step(model, data, nstep=settle_steps)
                self._opts[i].disableflags &= ~_SENSORS_OFF
                mujoco.mj_forward(model, data)
                if data.sensordata[body_floor].any() or data.xmat[self._trunk_id][8] < cos_down:
                    break
        return self._refresh(idx)

    # ------------------------------------------------------------------ pushes
    def push(self, idx, force, duration_s: float) -> None:
        """Apply a constant world-frame force (N) at the trunk's centre of mass of
        robots `idx` for `duration_s` s of physics time, starting with the next step."""
        idx = np.atleast_1d(idx)
        self._push_force[idx] = np.broadcast_to(np.asarray(force, dtype=float), (len(idx), 3))
        self._push_left[idx] = int(round(duration_s / self.models[0].opt.timestep))

    def _restart_targets(self, i: int) -> None:
        """A reset robot: no push, and a late robot's next targets are the ones it starts holding."""
        self._clear_push(i)
        if self._pending is not None:
            self._pending[i] = self._ctrl[i]

    def _clear_push(self, i: int) -> None:
        self._push_left[i] = 0
        self._push_force[i] = 0.0
        self.datas[i].xfrc_applied[self._trunk_id, :3] = 0.0

    # ------------------------------------------------------------------ stepping
    def step(self, joint_targets: np.ndarray) -> RobotState:
        """Advance every robot one policy step (40 physics steps) towards the
        desired joint positions `joint_targets` (N, 12); MuJoCo clamps them to
        the joint ranges (actuator ctrlrange).  Sensors are read once per
        policy step, so they are switched off for the first 39 physics steps."""
        if self._pool is None:
            self._step_robots(range(self.num), joint_targets)
        else:
            for done in [self._pool.submit(self._step_robots, robots, joint_targets) for robots in self._slices_of_robots]:
                done.result()
        unstable = [i for i, counts in enumerate(self._warnings) if counts[_UNSTABLE]]
        if unstable:
            raise SkillswitchError(f"the simulation of robot {unstable[0]} went unstable (non-finite or huge "
                                   "accelerations, which MuJoCo answers by resetting the robot): a force or setting is "
                                   "beyond what the model can take")
        self.state = self._snapshot()
        return self.state

    def _step_robots(self, robots: range, joint_targets: np.ndarray) -> None:
        for i in robots:
            opt = self._opts[i]
            opt.disableflags |= _SENSORS_OFF
            if self._latency is None:
                self._ctrl[i][:] = joint_targets[i]
                self._advance(i, SUBSTEPS - 1)
            else:
                self._advance_delayed(i, joint_targets[i])
            opt.disableflags &= ~_SENSORS_OFF
            self._advance(i, 1)
            self._sensors[i] = self._sensordata[i]

    def _advance_delayed(self, i: int, targets: np.ndarray) -> None:
        """The first SUBSTEPS - 1 physics steps of robot i under its action delays (`set_action_delay`)."""
        if self._late[i]:
            targets, self._pending[i] = self._pending[i].copy(), targets
        latency = int(self._latency[i])
        if latency:
            self._advance(i, latency)
        self._ctrl[i][:] = targets
        if latency < SUBSTEPS - 1:
            self._advance(i, SUBSTEPS - 1 - latency)

    def _advance(self, i: int, nstep: int) -> None:
        """`nstep` physics steps of robot i, ending its push when it runs out."""
        model, data = self.models[i], self.datas[i]
        left = self._push_left[i]
        if not left:
            mujoco.mj_step(model, data, nstep)
            return
        left = int(left)
        pushed = min(left, nstep)
        data.xfrc_applied[self._trunk_id, :3] = self._push_force[i]
        mujoco.mj_step(model, data, nstep=pushed)
        self._push_left[i] = left - pushed
        if left == pushed:
            self._clear_push(i)
            if nstep > pushed:
                mujoco.mj_step(model, data, nstep=nstep - pushed)

    def _refresh(self, idx) -> RobotState:
        for i in np.atleast_1d(idx):
            self._sensors[i] = self._sensordata[int(i)]
        self.state = self._snapshot()
        return self.state

    def _snapshot(self) -> RobotState:
        n = self.num
        s, floats, contacts = _derived(self._sensors, *self._derived_columns)
        pos, quat, axes, lin_vel, ang_vel, q, qd, tau, feet, feet_vel, force, yaw_rate = self._sensor_views(s)
        foot_contact, body_contact, base_contact = _CONTACT_VIEWS(contacts)
        gravity, lin_vel_heading = _FLOAT_VIEWS(floats)
        return RobotState(
            base_pos=pos, base_quat=quat,
            # rows of the reshaped block are the base axes; transposed, they are columns
            base_rot=axes.reshape(n, 3, 3).transpose(0, 2, 1),
            lin_vel_world=lin_vel, ang_vel_base=ang_vel, joint_pos=q, joint_vel=qd, joint_torque=tau,
            foot_pos=feet.reshape(n, 4, 3), foot_vel=feet_vel.reshape(n, 4, 3), foot_force=force,
            foot_contact=foot_contact, body_contact=body_contact, base_contact=base_contact,
            gravity_base=gravity, lin_vel_heading=lin_vel_heading, yaw_rate=yaw_rate)


# `_derived`'s outputs as the snapshot's fields; an itemgetter makes all its views in one call
_ROWS = slice(None)
_CONTACT_VIEWS = operator.itemgetter((_ROWS, slice(0, 4)), (_ROWS, 4), (_ROWS, 5))   # each foot's, the body's, the base's
_FLOAT_VIEWS = operator.itemgetter((_ROWS, slice(0, 3)), (_ROWS, slice(3, 6)))       # gravity, heading-frame velocity


@njit(cache=True)
def _derived(sensors, x_axis, lin_vel, up, foot_force, base_floor, base_floor_end, body_floor_end):
    """The snapshot of the sensor block `sensors` (N, nsensordata), the other arguments its sensors'
    first columns: a copy of the block, (N, 6) floats, gravity in the base frame and the base velocity
    in the heading frame, and (N, 6) contacts, each foot's, the body's and the base's (a fall's)."""
    s = sensors.copy()
    n = s.shape[0]
    floats = np.empty((n, 6))
    contacts = np.empty((n, 6), dtype=np.bool_)
    for i in range(n):
        for k in range(3):
            floats[i, k] = -s[i, up + k]
        # heading frame: the floor-plane velocity rotated by minus the yaw, (vx + i vy) conj(h) / |h|
        # with h = hx + i hy the trunk's x axis on the floor plane
        hx, hy = s[i, x_axis], s[i, x_axis + 1]
        vx, vy = s[i, lin_vel], s[i, lin_vel + 1]
        scale = 1.0 / max(math.hypot(hx, hy), 1e-9)   # numpy's complex-by-real division is this product
        floats[i, 3] = (vx * hx - vy * -hy) * scale
        floats[i, 4] = (vx * -hy + vy * hx) * scale
        floats[i, 5] = s[i, lin_vel + 2]
        for f in range(4):
            contacts[i, f] = s[i, foot_force + f] > FOOT_CONTACT_FORCE_N
        # the contact sensors list the trunk, hips and thighs (a fall) before the calves
        down = False
        for k in range(base_floor, base_floor_end):
            down = down or s[i, k] != 0.0
        contacts[i, 5] = down
        for k in range(base_floor_end, body_floor_end):
            down = down or s[i, k] != 0.0
        contacts[i, 4] = down
    return s, floats, contacts
