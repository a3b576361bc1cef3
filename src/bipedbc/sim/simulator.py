"""The MuJoCo simulation of one episode: physics, actuator limits, pushes and ground truth.

Controllers never see this object; they get :class:`~bipedbc.sim.sensing.Measurement` values from a
sensor model. Ground truth read here is for logging, balance-loss detection and tests.
"""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np

from bipedbc.core.errors import SimulationError
from bipedbc.core.params import DCM_TIME_CONSTANT, ROBOT, SIM
from bipedbc.robot.model import RobotModel, load_model
from bipedbc.sim.mismatch import Mismatch, Motors, parse_mismatch, robot_for
from bipedbc.sim.pushes import Push

WARNINGS = {n: int(getattr(mujoco.mjtWarning, n)) for n in dir(mujoco.mjtWarning) if n.startswith("mjWARN_")}


POSE_FIELDS = ("subtree_com", "xipos", "xpos", "xmat")
"""The ``MjData`` fields of the trunk's pose a push reads (:meth:`Simulator.push_pose`), in its order."""

LAST_WARNING: list[str] = []
"""The text of MuJoCo's last warning in this process; empty while there was none. MuJoCo calls the handler the first
time a data meets each kind of warning (``mj_warning``), so until a warning has been seen no data's counters can be
non-zero and a step need not read them."""


def _record_warning(message: str) -> None:
    """MuJoCo warning handler: keep the text for the SimulationError instead of printing it."""
    LAST_WARNING[:] = [str(message).strip()]


mujoco.set_mju_user_warning(_record_warning)
_mj_step = mujoco.mj_step


def trunk_angle_from_xmat(xmat: np.ndarray) -> float:
    """Rotation about y of a body from its 3x3 rotation matrix (row-major 9-vector)."""
    return float(np.arctan2(xmat[2], xmat[8]))


def saturate_batch(tau: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """:meth:`Simulator.saturate` for (B, 6) torques and joint velocities at once (the same expressions)."""
    act = ROBOT.actuator
    peak, slope = act.peak_torque, act.peak_torque / act.max_speed
    lim = np.where(tau * qvel > 0.0, peak - np.abs(qvel) * slope, peak)
    lim = np.where(lim > 0.0, lim, 0.0)
    return np.where((-lim <= tau) & (tau <= lim), tau, np.where(tau > 0, lim, -lim))


def balance_readings(raw: np.ndarray, angle: np.ndarray) -> tuple:
    """:meth:`Simulator.balance_reading` of B simulators from their (B, 20) balance sensor rows and trunk angles:
    feet (B, 4), roll (B, 2), dcm_x (B,), angle (B,), normal forces (B, 2) (the same expressions). The roll angles
    go through ``math.atan2`` robot by robot: NumPy's vectorised arctan2 differs from it in the last bit for about
    3 % of small angles, which would make a batched episode's maximum foot slip differ from the one run alone."""
    atan2 = math.atan2
    roll = np.array([(atan2(r[6], r[8]), atan2(r[9], r[11])) for r in raw.tolist()]).reshape(len(raw), 2)
    return raw[:, [0, 2, 3, 5]], roll, raw[:, 12] + DCM_TIME_CONSTANT * raw[:, 15], angle, raw[:, 18:20]


class Simulator:
    """Advance the robot by one control period at a time with zero-order-hold torques."""

    def __init__(self, pushes: list[Push] | tuple[Push, ...] = (), duration: float = 4.0,
                 robot: RobotModel | None = None, mismatch: Mismatch | str | None = None):
        self.mismatch = parse_mismatch(mismatch)
        if robot is None:
            robot = load_model("planar") if self.mismatch.nominal else robot_for(self.mismatch)
        self.robot = robot
        self.motors = None if self.mismatch.nominal else Motors(self.mismatch)
        self.imu_offset = self.mismatch.get("imu_offset") + self.mismatch.get("ground_tilt")
        """What the IMU adds to the trunk's angle in the model's frame: its mounting offset, and the ground's
        tilt (gravity, which the IMU's tilt estimate refers to, is tilted by it in the model's frame)."""
        self.model = self.robot.model
        self.data = mujoco.MjData(self.model)
        self.robot.reset(self.data)
        self.substeps = SIM.physics_substeps
        self.dt = SIM.control_period
        self.tick = 0
        self.set_pushes(pushes, duration)
        self._pushed_last = False
        act = ROBOT.actuator
        self._tau_peak = act.peak_torque
        self._speed_max = act.max_speed * self.mismatch.get("speed_scale")
        self._grf = np.zeros((2, 3))
        self._cf = np.zeros(6)
        self._foot_geoms = tuple(
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_foot") for s in ("left", "right")
        )
        self.applied_torque = [0.0] * 6
        self._jd = self.robot.joint_dofs
        self._foot_bodies = list(self.robot.foot_bodies)
        jq, jd = self.robot.joint_qpos, self.robot.joint_dofs
        contiguous = bool(np.all(np.diff(jq) == 1) and np.all(np.diff(jd) == 1))
        self._jq = slice(int(jq[0]), int(jq[0]) + 6) if contiguous else jq
        self._jds = slice(int(jd[0]), int(jd[0]) + 6) if contiguous else jd
        act = np.asarray(self.robot.actuators)
        # the controls in JOINT_NAMES order: a slice where they are MuJoCo's order (a slice assigns in a third of
        # the time an index array takes, on every tick)
        self._act = slice(None) if np.array_equal(act, np.arange(self.model.nu)) else act
        self._warnings = self.data.warning.number  # a live view of MuJoCo's warning counters
        self._own_data = self.data
        self._ctrl = self.data.ctrl  # a live view (reading the attribute builds a new one every time)
        self._dcm_T = DCM_TIME_CONSTANT
        self._bal = self.robot.balance_sensors
        self.push_force_now = 0.0
        self.torque_factors: list[float] | None = None
        """Per-motor factors on the delivered torque (a motor fault, :mod:`bipedbc.sim.faults`); None: all 1."""
        self.unstable: str | None = None
        """MuJoCo's warning once the physics diverged (the episode ends there: the state is no longer valid)."""
        self.unstable_time: float | None = None

    def set_pushes(self, pushes: list[Push] | tuple[Push, ...], duration: float) -> None:
        """The pushes and the length of the episode (s), from the next tick on: each push's force at every physics
        step is tabled once (zero-order hold over one physics step). A live session (the operator console) moves a
        push that has not started yet; the ticks already simulated are not touched."""
        self.pushes = list(pushes)
        self.duration = duration
        self.n_ticks = int(round(duration / self.dt))
        n_phys = self.n_ticks * self.substeps + 1
        t_phys = np.arange(n_phys) * self.model.opt.timestep
        self._push_force = np.array([p.force(t_phys) for p in self.pushes]).reshape(len(self.pushes), n_phys)
        self._push_points = [p.point for p in self.pushes]
        # per tick: 0 = no force, 1 = one CoM push constant over the tick (one MuJoCo call), 2 = general
        ticks = self._push_force[:, :-1].reshape(len(self.pushes), self.n_ticks, self.substeps)
        acting = (ticks != 0.0).any(axis=2)  # (pushes, ticks): which pushes act during each tick
        constant = (ticks == ticks[:, :, :1]).all(axis=(0, 2)) if self.pushes else np.ones(self.n_ticks, dtype=bool)
        simple = len(self.pushes) == 1 and self.pushes[0].point is None
        mode = np.where(~acting.any(axis=0), 0, np.where(constant & simple, 1, 2))
        self._mode = mode.tolist()
        self._tick_force = (ticks[:, :, 0].sum(axis=0) if self.pushes else np.zeros(self.n_ticks)).tolist()
        # general ticks: the pushes that act during the tick, and the total force of each physics step
        self._tick_pushes = {k: np.flatnonzero(acting[:, k]).tolist() for k in np.flatnonzero(mode == 2).tolist()}
        self._step_force = self._push_force.sum(axis=0).tolist()

    def take_state(self, other: Simulator) -> None:
        """Continue from ``other``'s state (a simulator of the same compiled robot): MuJoCo's whole data (so the
        next step computes exactly what ``other``'s would) and the episode's own state (tick, motors, last torques).
        This simulator keeps its own pushes and length: a batch of episodes that share their start until their
        pushes begin runs that start once (:func:`bipedbc.rollout.batch.run_batch`)."""
        if other.model is not self.model:
            raise ValueError("take_state needs a simulator of the same compiled model")
        mujoco.mj_copyData(self.data, self.model, other.data)
        self.tick, self._pushed_last, self.push_force_now = other.tick, other._pushed_last, other.push_force_now
        self.applied_torque = copy.copy(other.applied_torque)
        self.motors = copy.deepcopy(other.motors)
        self.torque_factors = None if other.torque_factors is None else list(other.torque_factors)
        self.unstable, self.unstable_time = other.unstable, other.unstable_time

    def use_data(self, data: mujoco.MjData | None) -> None:
        """Step through ``data`` (a scratch shared by many simulators, :mod:`bipedbc.sim.scratch`) from now on; None:
        this simulator's own data again."""
        self.data = self._own_data if data is None else data
        self._warnings = self.data.warning.number
        self._ctrl = self.data.ctrl

    def push_pose(self) -> np.ndarray:
        """What a push reads of the data before it steps (:meth:`_apply_push`): the trunk's subtree CoM, CoM, origin
        and rotation from the last forward pass, as 18 numbers."""
        d, b = self.data, self.robot.trunk_body
        return np.concatenate([getattr(d, name)[b] for name in POSE_FIELDS])

    def set_push_pose(self, pose: np.ndarray) -> None:
        """Put back what :meth:`push_pose` read (into a scratch data holding this simulator's state)."""
        d, b = self.data, self.robot.trunk_body
        d.subtree_com[b], d.xipos[b], d.xpos[b], d.xmat[b] = pose[0:3], pose[3:6], pose[6:9], pose[9:18]

    def pushes_next_tick(self) -> bool:
        """Whether a push acts during the next tick."""
        return self.tick < self.n_ticks and self._mode[self.tick] != 0

    def first_push_tick(self) -> int:
        """The first tick during which a push acts (``n_ticks`` if none does): until then the pushes change
        nothing."""
        return next((k for k, mode in enumerate(self._mode) if mode != 0), self.n_ticks)

    def weaken_motor(self, joint: int, factor: float) -> None:
        """From now on motor ``joint`` delivers ``factor`` times its torque."""
        if self.torque_factors is None:
            self.torque_factors = [1.0] * 6
        self.torque_factors[joint] *= factor

    def set_foot_friction(self, side: int, mu: float) -> None:
        """From now on foot ``side`` (0 left, 1 right) meets the ground with friction ``mu`` (this simulator's
        own copy of the model: the compiled robot is shared)."""
        if self.model is self.robot.model:
            self.model = copy.deepcopy(self.model)
        self.model.geom_friction[self._foot_geoms[side]][0] = mu

    @property
    def time(self) -> float:
        return self.tick * self.dt

    def saturate(self, tau) -> list[float]:
        """Actuator limits: peak torque, falling linearly to zero at the no-load speed when the motor
        drives in the direction of motion (a DC motor's torque-speed line)."""
        peak, slope = self._tau_peak, self._tau_peak / self._speed_max
        out = []
        for t, w in zip(tau, self.data.qvel[self._jd].tolist(), strict=False):
            lim = peak - abs(w) * slope if t * w > 0.0 else peak
            lim = lim if lim > 0.0 else 0.0
            out.append(t if -lim <= t <= lim else (lim if t > 0 else -lim))
        return out

    def step(self, tau) -> None:
        """Apply joint torques ``tau`` (N·m, JOINT_NAMES order) for one control period."""
        if self.motors is None:
            tau = self.saturate(tau)
        else:
            tau = self.motors.delivered(self.saturate(self.motors.delayed(tau)), self.data.qpos[self._jq].tolist())
        if self.torque_factors is not None:
            tau = [t * f for t, f in zip(tau, self.torque_factors, strict=True)]
        self.advance(tau)

    def advance(self, tau) -> None:
        """One control period with torques ``tau`` already within the actuator limits (:meth:`saturate`, or
        :func:`saturate_batch` for many simulators at once). After MuJoCo warns (the physics diverged and
        MuJoCo reset the state), ``unstable`` holds its warning and the episode must end: a further step raises
        :class:`SimulationError`."""
        if self.unstable is not None:
            raise SimulationError(f"simulation stepped after it failed at t={self.time:.4f} s: {self.unstable}")
        d, m = self.data, self.model
        self.applied_torque = tau
        self._ctrl[self._act] = tau
        tick = self.tick
        mode = self._mode[tick] if tick < self.n_ticks else 0
        if mode == 0:
            if self._pushed_last:
                d.xfrc_applied[self.robot.trunk_body] = 0.0
            _mj_step(m, d, self.substeps)
            self.quiet_tick_stepped()
            return
        trunk = self.robot.trunk_body
        if mode == 1:
            # one push at the CoM, constant over this tick: apply once, step in one call
            d.xfrc_applied[trunk] = 0.0
            fx = self._tick_force[tick]
            self._apply_push(0, fx)
            self.push_force_now = fx
            self._pushed_last = True
            mujoco.mj_step(m, d, self.substeps)
        else:
            base = tick * self.substeps
            acting = [(i, self._push_force[i, base:base + self.substeps].tolist()) for i in self._tick_pushes[tick]]
            for k in range(self.substeps):
                d.xfrc_applied[trunk] = 0.0
                for i, forces in acting:
                    self._apply_push(i, forces[k])
                self.push_force_now = self._step_force[base + k]
                mujoco.mj_step(m, d)
            self._pushed_last = True
        self.tick += 1
        if LAST_WARNING:
            self._check_warnings()

    def quiet_tick_stepped(self, own_counters: bool = True) -> None:
        """The bookkeeping of a tick no push acts on, once its physics has stepped (here, or through a scratch that
        cleared the trunk's applied wrench itself, :mod:`bipedbc.sim.scratch`). ``own_counters``: whether this
        simulator's data holds the step's warning counters (not when a MuJoCo batch stepped it: the batch's row
        does, :meth:`check_warnings`)."""
        self.push_force_now = 0.0
        self._pushed_last = False
        self.tick += 1
        if own_counters and LAST_WARNING:
            self._check_warnings()

    def stepped_quietly(self, tau) -> bool:
        """The bookkeeping of a quiet tick whose physics a MuJoCo batch stepped with torques ``tau``
        (:mod:`bipedbc.sim.scratch`); returns :meth:`pushes_next_tick`."""
        self.applied_torque = tau
        self.quiet_tick_stepped(own_counters=False)
        return self.pushes_next_tick()

    def _check_warnings(self) -> None:
        self.check_warnings(self._warnings)

    def check_warnings(self, counts: np.ndarray) -> None:
        """Mark this simulation as failed if MuJoCo counted any warning in ``counts`` (its data's, or the row of a
        MuJoCo batch that stepped it, :mod:`bipedbc.sim.scratch`). MuJoCo resets the state itself on a non-finite
        or huge qpos/qvel/qacc and counts a warning: any warning at all is treated as a failed simulation."""
        if np.count_nonzero(counts):
            names = [n for n, i in WARNINGS.items() if counts[i]]
            text = LAST_WARNING[0] if LAST_WARNING else "non-finite or huge state"
            self.unstable = f"{', '.join(names)}: {text}"
            self.unstable_time = self.time

    def _apply_push(self, i: int, fx: float) -> None:
        """Add push ``i`` with force ``fx`` (N) to the trunk's applied wrench (about the trunk CoM).
        At the whole-body CoM the moment arm is the current offset of that CoM from the trunk's."""
        if fx == 0.0:
            return
        d = self.data
        trunk = self.robot.trunk_body
        point = self._push_points[i]
        if point is None:
            r = d.subtree_com[trunk] - d.xipos[trunk]
        else:
            r = d.xpos[trunk] + d.xmat[trunk].reshape(3, 3) @ np.array([point[0], 0.0, point[1]]) - d.xipos[trunk]
        # force (fx, 0, 0) at r: moment r x F = (0, r_z fx, -r_y fx)
        xfrc = d.xfrc_applied[trunk]
        xfrc[0] += fx
        xfrc[4] += r[2] * fx
        xfrc[5] -= r[1] * fx

    def foot_contact_forces(self) -> np.ndarray:
        """Ground reaction force on each foot (world frame, N), summed over its contacts."""
        d, m = self.data, self.model
        grf = self._grf
        grf[:] = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            for side, g in enumerate(self._foot_geoms):
                if c.geom1 == g or c.geom2 == g:
                    mujoco.mj_contactForce(m, d, i, self._cf)
                    f = c.frame.reshape(3, 3).T @ self._cf[:3]
                    # contact normal points from geom1 to geom2; the force on the foot pushes it up
                    if f[2] < 0:
                        f = -f
                    grf[side] += f
        return grf.copy()

    def normal_forces(self) -> tuple[float, float]:
        """Normal contact force on each foot (N): the feet's touch sensors, computed in the last physics step."""
        s = self.data.sensordata[self._bal]
        return float(s[18]), float(s[19])

    def balance_reading(self) -> tuple:
        """What the balance monitor needs, as plain floats: ((foot_l_x, foot_l_z, foot_r_x, foot_r_z),
        (roll_l, roll_r), dcm_x, trunk_angle, (normal_l, normal_r)). :func:`balance_readings` is the same
        for many simulators at once."""
        s = self.data.sensordata[self._bal].tolist()
        feet = (s[0], s[2], s[3], s[5])
        roll = (math.atan2(s[6], s[8]), math.atan2(s[9], s[11]))
        dcm_x = s[12] + self._dcm_T * s[15]
        d = self.data
        angle = float(d.qpos[self.robot.base_dofs[2]]) if self.robot.base == "planar" else \
            math.atan2(d.xmat[self.robot.trunk_body, 2], d.xmat[self.robot.trunk_body, 8])
        return feet, roll, dcm_x, angle, (s[18], s[19])

    def foot_positions(self) -> np.ndarray:
        """(2, 3) foot sphere centres (world, m)."""
        return self.data.xpos[self._foot_bodies]

    def foot_roll_angles(self) -> np.ndarray:
        """Rotation of each foot sphere about y (rad). A ball that rolls without slipping moves its
        centre by r * (change of this angle); slip is the displacement beyond that."""
        xm = self.data.xmat
        return [math.atan2(xm[b, 2], xm[b, 8]) for b in self.robot.foot_bodies]

    def true_features(self) -> np.ndarray:
        """The nine features of FEATURE_NAMES from ground truth."""
        d = self.data
        trunk = self.robot.trunk_body
        mujoco.mj_subtreeVel(self.model, d)
        com = d.subtree_com[trunk]
        vel = d.subtree_linvel[trunk]
        angle, rate = self.imu_truth()
        T = self._dcm_T
        return np.array([com[0], com[2], vel[0], vel[2], angle, rate,
                         com[0] + T * vel[0], com[2] + T * vel[2], angle + T * rate])

    def jerk_sample(self) -> tuple[float, float, float]:
        """The entries of :meth:`true_features` that the jerk cost differentiates (2, 3 and 5: the CoM's velocity in x
        and z, the trunk's rate), without computing the others: every tick of every episode that records its jerk."""
        d = self.data
        mujoco.mj_subtreeVel(self.model, d)
        vel = d.subtree_linvel[self.robot.trunk_body]
        return float(vel[0]), float(vel[2]), self.imu_truth()[1]

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """True joint angles and velocities (for the sensor model)."""
        return self.data.qpos[self._jq].copy(), self.data.qvel[self._jds].copy()

    def imu_reading(self) -> tuple[float, float]:
        """What the IMU would read without noise: :meth:`imu_truth` plus the mismatch's mounting offset and ground
        tilt (zero on the nominal robot)."""
        angle, rate = self.imu_truth()
        return angle + self.imu_offset, rate

    def imu_truth(self) -> tuple[float, float]:
        """True trunk tilt and angular rate about y (for the sensor model), from the current qpos/qvel
        (xmat and cvel lag one physics step behind after mj_step)."""
        d = self.data
        if self.robot.base == "planar":
            rot = self.robot.base_dofs[2]
            return float(d.qpos[rot]), float(d.qvel[rot])
        trunk = self.robot.trunk_body
        return trunk_angle_from_xmat(d.xmat[trunk]), float(d.qvel[self.robot.base_dofs[4]])
