"""The A1 in a second simulator: `A1Batch`'s interface backed by PyBullet and pybullet_data's own a1.urdf.

A sim-to-sim check: the policies were trained on this project's MJCF in MuJoCo; here
they drive a model written by others (Unitree's URDF as pybullet_data ships it) in
another engine.  What stays ours is the controller and what the policy sees: 1 kHz
physics, 40 physics steps per policy step, our PD law tau = Kp (q* - q) - Kd qdot
clipped at our torque limit, computed in Python before every physics step and applied
with TORQUE_CONTROL, and a `RobotState` in the same frames and conventions as
`A1Batch`'s.  Everything else (masses, inertias, collision shapes, joint limits,
contact and integration) is PyBullet's and the URDF's; docs/sim2sim.md lists how
they differ from ours.

One DIRECT physics client per robot, each with its own floor (whose friction is then the
robot's) and its robot at the origin: ten robots spaced apart in one client measured no
faster per robot (1.8 ms per robot and policy step either way, docs/sim2sim.md) and would
need offsets in every position.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import (
    GRAVITY,
    JOINT_KINDS,
    JOINT_LOWER,
    JOINT_UPPER,
    KD,
    KP,
    LEGS,
    NOMINAL_POSE,
    NUM_JOINTS,
    PHYSICS_HZ,
    SUBSTEPS,
    TORQUE_LIMIT,
)
from skillswitch.sim.physics import A1Batch, RobotState, _unit_quaternions

# the URDF names our hip / thigh / calf joints hip / upper / lower
URDF_JOINT_KINDS = {"hip": "hip", "thigh": "upper", "calf": "lower"}
URDF_JOINT_NAMES = tuple(f"{leg}_{URDF_JOINT_KINDS[kind]}_joint" for leg in LEGS for kind in JOINT_KINDS)
FOOT_LINKS = tuple(f"{leg}_toe" for leg in LEGS)
# the fixed massless link at the trunk's origin: its frame is our `imu` site
IMU_LINK = "imu_link"
# the body of a1.xml each non-foot URDF link belongs to (the trunk itself is link -1): our hips
# carry the outer motor the URDF gives a link of its own, the shoulder
URDF_LINK_BODIES = {IMU_LINK: "trunk", **{f"{leg}_{link}": f"{leg}_{body}" for leg in LEGS for link, body in (
    ("hip", "hip"), ("upper_shoulder", "hip"), ("upper", "thigh"), ("lower", "calf"))}}


class LinkMasses(NamedTuple):
    """The one field of an MjModel the evaluation reads of a sim (`sim.models[0].body_mass.sum()`)."""

    body_mass: np.ndarray


def _pybullet():
    try:
        import pybullet
        import pybullet_data
    except ImportError:
        raise SkillswitchError("simulator 'pybullet' needs the pybullet package: "
                               "pip install 'skillswitch[sim2sim]'") from None
    return pybullet, pybullet_data


def _wxyz(xyzw) -> np.ndarray:
    return np.array((xyzw[3], xyzw[0], xyzw[1], xyzw[2]))


def _xyzw(wxyz) -> tuple:
    return (wxyz[1], wxyz[2], wxyz[3], wxyz[0])


class PyBulletA1Batch:
    """N A1 robots in PyBullet, stepped together at the policy rate like `A1Batch`."""

    def __init__(self, num: int, friction: float | np.ndarray = 1.0):
        if int(num) < 1:
            raise SkillswitchError(f"number of robots must be >= 1, got {num}")
        self._pb, data = _pybullet()
        self.num = int(num)
        self._clients, self._robots, self._floors = [], [], []
        for _ in range(self.num):
            self._connect(data.getDataPath())
        self._name_links()
        # MuJoCo's batch of one lends its checks and its snapshot: A1Batch's, read from a sensor block
        # laid out as a1.xml's, so the same fields, frames and array types (the rewards' compiled code fits)
        self._reference = ref = A1Batch(1)
        self._slices, self._derived_columns, self._sensor_views = ref._slices, ref._derived_columns, ref._sensor_views
        self._sensors = np.zeros((self.num, ref._sensors.shape[1]))
        pb, c, r = self._pb, self._clients[0], self._robots[0]
        dyn = pb.getDynamicsInfo(r, -1, physicsClientId=c)
        self._trunk_mass, self._trunk_inertia = dyn[0], np.array(dyn[2])
        # PyBullet's base frame is the trunk's principal inertial frame; resets place the URDF link frame
        self._trunk_inertial = (dyn[3], dyn[4])
        masses = np.array([dyn[0]] + [pb.getDynamicsInfo(r, j, physicsClientId=c)[0] for j in range(self._num_links)])
        self.models = [LinkMasses(masses.copy()) for _ in range(self.num)]
        self._floor_friction = np.ones(self.num)
        self._targets = np.tile(NOMINAL_POSE, (self.num, 1))
        self._torque = np.zeros((self.num, NUM_JOINTS))
        self._push_force = np.zeros((self.num, 3))
        self._push_left = np.zeros(self.num, dtype=np.int64)   # physics steps of push remaining
        self.stand_height = self._standing_trunk_height()
        self.set_friction(np.arange(self.num), friction)
        for i in range(self.num):
            self._place_standing(i, None, 0.0)
        self.state = self._snapshot()

    # ------------------------------------------------------------------ setup
    def _connect(self, data_path: str) -> None:
        pb = self._pb
        c = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, -GRAVITY, physicsClientId=c)
        pb.setTimeStep(1.0 / PHYSICS_HZ, physicsClientId=c)
        floor = pb.loadURDF(f"{data_path}/plane.urdf", physicsClientId=c)
        # without the flag PyBullet recomputes each link's inertia from its collision shape
        robot = pb.loadURDF(f"{data_path}/a1/a1.urdf", (0, 0, 0.4), flags=pb.URDF_USE_INERTIA_FROM_FILE,
                            physicsClientId=c)
        for link in range(-1, pb.getNumJoints(robot, physicsClientId=c)):
            # PyBullet's default velocity drag (0.04) has no counterpart in MuJoCo; the floor's friction
            # alone sets the contact's (PyBullet multiplies the two bodies' coefficients)
            pb.changeDynamics(robot, link, linearDamping=0.0, angularDamping=0.0, lateralFriction=1.0, physicsClientId=c)
        self._clients.append(c)
        self._robots.append(robot)
        self._floors.append(floor)

    def _name_links(self) -> None:
        pb, c, r = self._pb, self._clients[0], self._robots[0]
        self._num_links = pb.getNumJoints(r, physicsClientId=c)
        info = [pb.getJointInfo(r, j, physicsClientId=c) for j in range(self._num_links)]
        joints = {i[1].decode(): i[0] for i in info}
        links = {i[12].decode(): i[0] for i in info}
        missing = ([n for n in URDF_JOINT_NAMES if n not in joints]
                   + [n for n in FOOT_LINKS + tuple(URDF_LINK_BODIES) if n not in links])
        if missing:
            raise SkillswitchError(f"pybullet_data's a1.urdf lacks {', '.join(missing)}")
        self._joints = [joints[n] for n in URDF_JOINT_NAMES]
        self._imu = links[IMU_LINK]
        self._state_links = [self._imu] + [links[n] for n in FOOT_LINKS]
        self._foot_of_link = {links[n]: f for f, n in enumerate(FOOT_LINKS)}
        self._body_of_link = {-1: "trunk", **{links[n]: body for n, body in URDF_LINK_BODIES.items()}}
        for i in range(self.num):   # PyBullet's default velocity motors would fight the torques
            pb.setJointMotorControlArray(self._robots[i], self._joints, pb.VELOCITY_CONTROL,
                                         forces=[0.0] * NUM_JOINTS, physicsClientId=self._clients[i])
        self._foot_radius = pb.getCollisionShapeData(r, links[FOOT_LINKS[0]], physicsClientId=c)[0][3][0]

    def _standing_trunk_height(self) -> float:
        """Trunk height at which the nominal pose's lowest foot just touches the floor (as `A1Batch`'s)."""
        self._place(0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), NOMINAL_POSE)
        feet = self._pb.getLinkStates(self._robots[0], self._state_links[1:], computeForwardKinematics=1,
                                      physicsClientId=self._clients[0])
        return float(-min(f[4][2] for f in feet) + self._foot_radius + 1e-3)

    def set_friction(self, idx, friction) -> None:
        """Set the floor's sliding friction coefficient for robots `idx`."""
        idx = np.atleast_1d(idx)
        values = np.broadcast_to(np.asarray(friction, dtype=float), idx.shape)
        self._reference.set_friction(np.zeros(len(idx), dtype=int), values)   # A1Batch's checks and message
        for i, f in zip(idx, values):
            self._pb.changeDynamics(self._floors[i], -1, lateralFriction=float(f), physicsClientId=self._clients[i])
            self._floor_friction[i] = f

    def friction(self) -> np.ndarray:
        return self._floor_friction.copy()

    def set_payload(self, idx, payload_kg) -> None:
        """Add `payload_kg` to the trunk mass of robots `idx`, scaling its inertia with it (as `A1Batch`)."""
        idx = np.atleast_1d(idx)
        values = np.broadcast_to(np.asarray(payload_kg, dtype=float), idx.shape)
        # A1Batch's checks and message (its trunk is 1 g heavier: it carries the URDF's imu link)
        self._reference.set_payload(np.zeros(len(idx), dtype=int), values)
        nominal = self._trunk_mass
        for i, extra in zip(idx, values):
            scale = (nominal + extra) / nominal
            self._pb.changeDynamics(self._robots[i], -1, mass=nominal + extra,
                                    localInertiaDiagonal=(self._trunk_inertia * scale).tolist(),
                                    physicsClientId=self._clients[i])
            self.models[i].body_mass[0] = nominal + extra

    # ------------------------------------------------------------------ resets
    def _place(self, i: int, trunk_pos, trunk_wxyz, joint_pos) -> None:
        """Put robot i's trunk link frame at `trunk_pos`, `trunk_wxyz`, its joints at `joint_pos`, all at rest."""
        pb, c, r = self._pb, self._clients[i], self._robots[i]
        com_pos, com_orn = pb.multiplyTransforms(trunk_pos, _xyzw(trunk_wxyz), *self._trunk_inertial)
        pb.resetBasePositionAndOrientation(r, com_pos, com_orn, physicsClientId=c)
        pb.resetBaseVelocity(r, (0, 0, 0), (0, 0, 0), physicsClientId=c)
        for j, q in zip(self._joints, joint_pos):
            pb.resetJointState(r, j, float(q), 0.0, physicsClientId=c)
        self._targets[i] = joint_pos
        self._torque[i] = 0.0
        self._push_left[i] = 0

    def _place_standing(self, i: int, rng: np.random.Generator | None, joint_noise: float) -> None:
        q = NOMINAL_POSE.copy()
        if rng is not None and joint_noise > 0:
            q += rng.uniform(-joint_noise, joint_noise, size=NUM_JOINTS)
        self._place(i, (0.0, 0.0, self.stand_height), (1.0, 0.0, 0.0, 0.0), np.clip(q, JOINT_LOWER, JOINT_UPPER))

    def reset_standing(self, idx, rng: np.random.Generator, joint_noise: float = 0.05) -> RobotState:
        """Robots `idx` at the origin in the nominal pose +- uniform `joint_noise` rad, at rest
        (the same draws from `rng` as `A1Batch.reset_standing`)."""
        for i in np.atleast_1d(idx):
            self._place_standing(int(i), rng, joint_noise)
        self.state = self._snapshot()
        return self.state

    def reset_fallen(self, idx, rng: np.random.Generator, drop_height: float = 0.5,
                     settle_s: float = 1.0, max_tries: int = 20) -> RobotState:
        """Drop robots `idx` as `A1Batch.reset_fallen` does (the same draws from `rng`): random
        orientation and joints held by the PD, `settle_s` s of landing, redrawn unless down."""
        settle_steps = max(1, int(round(settle_s * PHYSICS_HZ)))
        cos_down = np.cos(np.deg2rad(45.0))
        for i in np.atleast_1d(idx):
            i = int(i)
            for _ in range(max_tries):
                self._place(i, (0.0, 0.0, drop_height), _unit_quaternions(rng, 1)[0],
                            rng.uniform(JOINT_LOWER, JOINT_UPPER))
                for _ in range(settle_steps):
                    self._physics_step([i])
                _, rot, _, _ = self._frame(i)
                if self._contacts(i)[1] or rot[2, 2] < cos_down:   # down: a non-foot part touches
                    break
        self.state = self._snapshot()
        return self.state

    # ------------------------------------------------------------------ pushes
    def push(self, idx, force, duration_s: float) -> None:
        """A constant world-frame force (N) at the trunk's centre of mass of robots `idx` for
        `duration_s` s of physics time, from the next step on."""
        idx = np.atleast_1d(idx)
        self._push_force[idx] = np.broadcast_to(np.asarray(force, dtype=float), (len(idx), 3))
        self._push_left[idx] = int(round(duration_s * PHYSICS_HZ))

    # ------------------------------------------------------------------ stepping
    def step(self, joint_targets: np.ndarray) -> RobotState:
        """Advance every robot one policy step (40 physics steps) towards `joint_targets` (N, 12),
        clipped to the joint ranges as MuJoCo clips the position actuators' controls."""
        self._targets[:] = np.clip(joint_targets, JOINT_LOWER, JOINT_UPPER)
        robots = range(self.num)
        for _ in range(SUBSTEPS):
            self._physics_step(robots)
        self.state = self._snapshot()
        bad = np.flatnonzero(~np.isfinite(self._sensors).all(axis=1))
        if bad.size:
            raise SkillswitchError(f"the PyBullet simulation of robot {bad[0]} went unstable (non-finite state)")
        return self.state

    def _physics_step(self, robots) -> None:
        """One 1 ms step of `robots`: our PD from the joint states now, then PyBullet's integration."""
        pb = self._pb
        for i in robots:
            c, r = self._clients[i], self._robots[i]
            joints = pb.getJointStates(r, self._joints, physicsClientId=c)
            q = np.array([j[0] for j in joints])
            qd = np.array([j[1] for j in joints])
            tau = np.clip(KP * (self._targets[i] - q) - KD * qd, -TORQUE_LIMIT, TORQUE_LIMIT)
            self._torque[i] = tau
            pb.setJointMotorControlArray(r, self._joints, pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=c)
            if self._push_left[i]:
                com = pb.getBasePositionAndOrientation(r, physicsClientId=c)[0]
                pb.applyExternalForce(r, -1, self._push_force[i].tolist(), com, pb.WORLD_FRAME, physicsClientId=c)
                self._push_left[i] -= 1
            pb.stepSimulation(physicsClientId=c)

    # ------------------------------------------------------------------ the snapshot
    def _frame(self, i: int):
        """Robot i's trunk (imu) pose and velocity and its feet's: position (3,), rotation base -> world
        (3, 3), and the link states of the feet."""
        links = self._pb.getLinkStates(self._robots[i], self._state_links, computeLinkVelocity=1,
                                       computeForwardKinematics=1, physicsClientId=self._clients[i])
        imu = links[0]
        rot = np.array(self._pb.getMatrixFromQuaternion(imu[5])).reshape(3, 3)
        return imu, rot, links[1:], np.array(imu[4])

    def _contacts(self, i: int) -> tuple[np.ndarray, set[str]]:
        """Robot i's floor contacts: each foot's normal force (4,) and the names of the bodies of
        a1.xml's contact sensors (trunk, FR_hip, ..., RL_calf) whose URDF links touch the floor."""
        force = np.zeros(4)
        bodies = set()
        for point in self._pb.getContactPoints(self._robots[i], self._floors[i], physicsClientId=self._clients[i]):
            link, distance, normal_force = point[3], point[8], point[9]
            foot = self._foot_of_link.get(link)
            if foot is not None:
                force[foot] += normal_force
            elif distance <= 0.0 or normal_force > 0.0:   # touching, as MuJoCo's contact sensor's "found"
                bodies.add(self._body_of_link[link])
        return force, bodies

    def _write_sensors(self, i: int) -> None:
        """Robot i's row of the sensor block, column for column what a1.xml's sensors read."""
        row, sl = self._sensors[i], self._slices
        imu, rot, feet, pos = self._frame(i)
        ang_vel_world = np.array(imu[7])
        row[sl["base_pos"]] = pos
        row[sl["base_quat"]] = _wxyz(imu[5])
        row[sl["base_axes"]] = rot.T.ravel()   # the x, y and z axes in world, one after the other
        row[sl["base_linvel"]] = imu[6]
        row[sl["base_angvel"]] = rot.T @ ang_vel_world
        row[sl["up_base"]] = rot[2]             # world up in the base frame
        row[sl["ang_vel_world"]] = ang_vel_world
        joints = self._pb.getJointStates(self._robots[i], self._joints, physicsClientId=self._clients[i])
        row[sl["joint_pos"]] = [j[0] for j in joints]
        row[sl["joint_vel"]] = [j[1] for j in joints]
        row[sl["joint_torque"]] = self._torque[i]
        row[sl["foot_pos"]] = np.ravel([f[4] for f in feet])
        row[sl["foot_vel"]] = np.ravel([f[6] for f in feet])
        force, bodies = self._contacts(i)
        row[sl["foot_force"]] = force
        row[sl["body_floor"]] = 0.0
        for body in bodies:
            row[sl[f"{body}_floor"]] = 1.0

    def _snapshot(self) -> RobotState:
        for i in range(self.num):
            self._write_sensors(i)
        return A1Batch._snapshot(self)

    def close(self) -> None:
        """Disconnect the physics clients (each holds its world in memory until then)."""
        for c in self._clients:
            self._pb.disconnect(physicsClientId=c)
        self._clients = []
