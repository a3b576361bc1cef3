"""Every physical and control parameter of bipedbc, in one place.

Each value carries its source: a public figure of MIT's Little HERMES (Ramos & Kim, IEEE T-RO 2019,
"Dynamic locomotion synchronization of bipedal robot and human operator via bilateral feedback
teleoperation"; the Little HERMES hardware description in Ramos, Kim & Kim, ICRA 2018/2019;
actuator figures of the MIT mini-cheetah-class module) or the word "estimate" where nothing is
published. Other modules import from here and never restate a number: the MJCF in
``robot/little_hermes/`` is generated from :data:`ROBOT` (``bipedbc build-model``) and a test checks
that the committed XML still matches it.

Coordinates follow the paper: x lateral, y forward, z up; the frontal plane is x-z and trunk rotation
is about y. The world origin lies on the ground midway between the two feet.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from bipedbc.core.errors import ConfigError

GRAVITY = 9.81
"""Gravitational acceleration used by the simulator and every controller (m/s^2; the paper's g)."""


@dataclass(frozen=True)
class ActuatorParams:
    """One joint actuator (all six are the same module)."""

    peak_torque: float = 17.0
    """Peak output torque (N·m). Public figure of the module; the simulator saturates here."""
    continuous_torque: float = 6.9
    """Continuous output torque (N·m). Public figure; reported, not enforced (episodes are seconds)."""
    max_speed: float = 40.0
    """Maximum output speed (rad/s). Public figure; torque falls linearly to zero at this speed."""
    gear_ratio: float = 6.0
    """Planetary reduction. Public figure; used for encoder resolution at the output."""
    armature: float = 0.0023
    """Reflected rotor inertia at the output (kg·m^2). Public figure ("output inertia")."""
    damping: float = 0.02
    """Viscous joint damping at the output (N·m·s/rad). Estimate (gearbox and belt losses)."""
    module_mass: float = 0.48
    """Mass of one module (kg). Public figure; all six sit in the trunk and are part of trunk_mass."""


@dataclass(frozen=True)
class RobotParams:
    """Mass, geometry and contact parameters of the Little-HERMES-class biped."""

    trunk_mass: float = 5.10
    """Trunk mass incl. the six 0.48 kg actuators, battery and electronics (kg). Estimate: 85 % of 6.0 kg."""
    trunk_half_size: tuple[float, float, float] = (0.11, 0.075, 0.10)
    """Half extents of the trunk box (x, y, z) in m, used for its inertia. Estimate from photographs."""
    thigh_mass: float = 0.30
    """Thigh link mass (kg). Estimate: carbon tube, belt and pulley; actuators are in the trunk."""
    shank_mass: float = 0.12
    """Shank link mass (kg). Estimate."""
    foot_mass: float = 0.03
    """Foot sphere mass (kg). Estimate (rubber ball)."""
    thigh_length: float = 0.20
    """Hip-to-knee distance (m). Estimate."""
    shank_length: float = 0.20
    """Knee-to-foot-centre distance (m). Estimate."""
    link_radius: float = 0.012
    """Radius of the capsules that draw the thigh and shank (m). Estimate; legs carry no collision."""
    hip_lateral_offset: float = 0.07
    """Lateral distance from the trunk centre line to each hip joint (m). Estimate."""
    hip_vertical_offset: float = -0.06
    """Height of the hip joints relative to the trunk centre of mass (m). Estimate."""
    foot_radius: float = 0.015
    """Radius of the spherical point foot (m). Estimate."""
    stance_width: float = 0.18
    """Lateral distance between the two foot centres in the nominal stance, the paper's d_R (m). Estimate."""
    com_height: float = 0.40
    """Nominal height of the whole-body CoM above the ground, the paper's h_R (m). Estimate."""
    friction: float = 0.8
    """Foot-ground Coulomb friction coefficient. Estimate (rubber on lab floor)."""
    hip_abad_range: tuple[float, float] = (-0.6, 0.6)
    """Hip abduction/adduction range (rad). Estimate."""
    hip_flex_range: tuple[float, float] = (-1.6, 1.6)
    """Hip flexion/extension range (rad). Estimate."""
    knee_range: tuple[float, float] = (0.05, 2.6)
    """Knee range (rad, positive = flexed). Estimate; the lower stop keeps the knee off singularity."""
    actuator: ActuatorParams = field(default_factory=ActuatorParams)

    @property
    def leg_mass(self) -> float:
        return self.thigh_mass + self.shank_mass + self.foot_mass

    @property
    def total_mass(self) -> float:
        """Whole-robot mass, the paper's m_R (kg)."""
        return self.trunk_mass + 2.0 * self.leg_mass

    @property
    def trunk_inertia(self) -> tuple[float, float, float]:
        """Principal inertia of the trunk box (kg·m^2)."""
        a, b, c = (2.0 * s for s in self.trunk_half_size)
        m = self.trunk_mass
        return (m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0, m * (a * a + b * b) / 12.0)


@dataclass(frozen=True)
class SimParams:
    """Simulation timing and contact model."""

    control_period: float = 0.0018
    """Control period (s). The paper's 1.8 ms, robot and simulator alike."""
    physics_substeps: int = 2
    """Physics steps per control period (physics step 0.9 ms). Chosen by convergence: the FRC
    contact-loss thresholds of 10 ms and 100 ms pulses and a 1 s ramp were identical (1 N grid) with
    2, 4 and 8 substeps, so the cheapest was kept."""
    contact_stiffness: float = 60000.0
    """Normal stiffness of the foot-ground contact (N/m), a solid rubber ball on a hard floor
    (~0.5 mm compression under half the body weight). Estimate. MuJoCo solref in direct form."""
    contact_damping: float = 500.0
    """Normal damping of the foot-ground contact (N·s/m). Estimate (about critical for one leg's share)."""
    contact_solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    """MuJoCo solimp of the foot contact: impedance near 1 so the stiffness above is what acts."""
    impratio: float = 10.0
    """MuJoCo impratio: makes friction stiffer than the normal direction (elliptic cones)."""
    noslip_iterations: int = 3
    """MuJoCo noslip solver iterations: remove the creep of MuJoCo's soft friction, so a foot whose
    force lies inside the friction cone does not slide (without it a foot creeps ~1 mm in 2 s at 60 %
    of the friction limit, which would read as foot slip)."""

    @property
    def physics_dt(self) -> float:
        return self.control_period / self.physics_substeps


@dataclass(frozen=True)
class JointTorqueParams:
    """The joint torque controller shared by every balance controller (equation 5, figure 6d-e)."""

    wrench_weights: tuple[float, float, float] = (1.0, 1.0, 10.0)
    """Weights of the wrench error [F_x, F_z, M_y] in the GRF QP (1/N^2, 1/N^2, 1/(N·m)^2). M_y is
    weighted up because it is ~10x smaller in magnitude than the forces."""
    tangential_regularisation: float = 1e-6
    """Weight of sum_i (f_xi - rho f_zi)^2, rho = W_x/W_z, in the QP (1/N^2): among exact solutions,
    the one whose foot forces are parallel to the resultant (least friction on either foot). Small
    against the wrench weights, so a feasible wrench is reproduced to ~1e-8."""
    force_regularisation: float = 1e-9
    """Weight of |f|^2 in the QP (1/N^2): keeps the Hessian positive definite."""
    friction_margin: float = 0.75
    """Friction coefficient the QP assumes, as a fraction of the true one (keeps a safety margin)."""
    fz_min: float = 3.0
    """Minimum normal force per foot (N): the shared preload that keeps an unloaded foot on the ground."""
    fz_max: float = 150.0
    """Maximum normal force per foot (N): about 2.5x body weight, within the knee torque limit."""
    foot_y_stiffness: float = 200.0
    """Weak posture term (N/m) that keeps each foot's sagittal (y) position, the direction the
    frontal-plane wrench does not fix."""
    foot_y_damping: float = 4.0
    """Damping of the sagittal posture term (N·s/m)."""


@dataclass(frozen=True)
class FRCGains:
    """Gains of the conventional fixed-reference-configuration controller (figure 8).

    Produced by ``bipedbc tune-frc`` (see docs/frc_tuning.md for the command, the push set and the
    calmness constraint); edit only by re-running it.
    """

    kp: tuple[float, float, float] = (1141.0, 1830.0, 62.62)
    """Stiffness on [CoM x (N/m), CoM z (N/m), trunk angle (N·m/rad)]."""
    kd: tuple[float, float, float] = (108.9, 40.35, 6.033)
    """Damping on [CoM x (N·s/m), CoM z (N·s/m), trunk angle (N·m·s/rad)]."""
    ki_x: float = 0.0
    """Integral gain on CoM x (N/(m·s)); 0 for ``frc``, set in FRC_I_GAINS for ``frc_i``."""
    integral_limit: float = 20.0
    """Anti-windup bound on the integral term's force (N)."""


FRC_GAINS = FRCGains()
"""Gains of ``frc`` (PD): ``bipedbc tune-frc --controller frc`` (120 trials, seed 0), best trial 78:
mean 0.813 of the reference limit on the tuning pushes, standing torque jitter 0.249 N·m."""

FRC_I_GAINS = FRCGains(kp=(564.9, 4955.0, 48.51), kd=(100.7, 83.49, 3.853), ki_x=4187.0)
"""Gains of ``frc_i`` (PD + integral action on the CoM x position): ``bipedbc tune-frc --controller
frc_i`` (120 trials, seed 0), best trial 31: mean 0.815 of the reference limit on the tuning pushes,
standing torque jitter 0.216 N·m."""


@dataclass(frozen=True)
class SensingParams:
    """Simulated sensors of a small robot. ``realistic`` uses these values, ``ideal`` zeroes them."""

    encoder_counts_per_rev: int = 16384
    """Motor-side encoder resolution (counts/rev). 14-bit magnetic encoder of the module; at the
    output the quantum is 2*pi/(16384*6) = 6.4e-5 rad."""
    encoder_offset_std: float = 0.002
    """Per-episode calibration offset of each joint (rad, 1 sigma). Estimate (zeroing error)."""
    encoder_noise_std: float = 6.4e-5
    """White noise on each joint reading (rad, 1 sigma): one output count. Estimate."""
    velocity_filter_hz: float = 150.0
    """Cut-off of the first-order filter on finite-differenced joint velocity (Hz). Estimate
    (typical of motor drivers)."""
    imu_angle_noise_std: float = 0.0009
    """White noise of the IMU's tilt estimate (rad, 1 sigma = 0.05 deg). Estimate from MEMS AHRS
    data sheets (e.g. VectorNav VN-100: 0.05 deg rms roll/pitch)."""
    imu_angle_bias_std: float = 0.0017
    """Per-episode bias of the tilt estimate (rad, 1 sigma = 0.1 deg). Estimate."""
    gyro_noise_std: float = 0.004
    """Gyro white noise per sample (rad/s, 1 sigma): 0.014 deg/s/sqrt(Hz) (BMI088 data sheet) at the
    278 Hz Nyquist band of a 1.8 ms sample."""
    gyro_bias_std: float = 0.0017
    """Per-episode gyro bias (rad/s, 1 sigma = 0.1 deg/s). Estimate (residual after calibration)."""
    gyro_quantum: float = 0.00107
    """Gyro quantisation (rad/s): 16 bit over +-2000 deg/s (BMI088 data sheet)."""
    latency_ticks: int = 1
    """Sensing-to-actuation latency in control ticks: torques applied in tick k come from sensor
    samples taken at the end of tick k-1. Estimate (one bus round trip)."""


@dataclass(frozen=True)
class BalanceThresholds:
    """Criteria for balance loss (section 2.3.1 and 2.4.1)."""

    contact_loss_height: float = 0.005
    """A foot's vertical displacement that counts as loss of foot-ground contact (m). The paper's
    criterion on the robot; 5 mm."""
    slip_distance: float = 0.002
    """A foot's lateral displacement that counts as foot slip (m). Estimate."""
    trunk_tilt: float = 0.349
    """Trunk angle that counts as balance loss (rad; 20 degrees, the paper's criterion)."""
    unloaded_force: float = 0.5
    """A foot whose normal force is below this is reported as unloaded (N); alone it is no loss."""


@dataclass(frozen=True)
class LimitParams:
    """Idealisations of the reference limit (``bipedbc limit``)."""

    lean_margin: float = 0.02
    """How close to the support edge the CoM may lean into a push (m). Estimate: keeps a 2 cm margin
    for the DCM, so the lean is d/2 - 0.02 = 0.07 m."""
    horizon_after_push: float = 2.0
    """Time simulated after the push ends to see that the pendulum comes back (s)."""


@dataclass(frozen=True)
class HumanParams:
    """The synthetic operator standing on the BFI force plate (frontal plane).

    Body figures: the paper's operator (88 kg, 1.85 m); segment-derived values from Winter,
    *Biomechanics and Motor Control of Human Movement* (4th ed., 2009, table 4.1). Control figures:
    Peterka, J Neurophysiol 88 (2002) (delayed PD balance control, 100-200 ms loop delay); Loram & Lakie,
    J Physiol 545 (2002) (intrinsic ankle stiffness ~91 % of the gravitational load stiffness m g h);
    Horak & Nashner, J Neurophysiol 55 (1986) and Maki & McIlroy (1997) (pre-programmed, context-
    dependent postural reactions: an experienced person leans into an expected sustained force)."""

    mass: float = 88.0
    """Operator mass (kg). The paper."""
    height: float = 1.85
    """Operator stature (m). The paper."""
    com_height_ratio: float = 0.553
    """Whole-body CoM height as a fraction of stature. Winter (2009): ~0.55-0.57; gives h_H = 1.023 m."""
    foot_distance: float = 0.30
    """Distance between the centres of the two feet on the force plate, the paper's d_H (m). Estimate:
    feet under the hips (Winter's hip width 0.191 H = 0.35 m, less a foot width)."""
    radius_of_gyration_ratio: float = 0.20
    """Whole-body radius of gyration about the frontal (antero-posterior) axis through the CoM, as a
    fraction of stature. Estimate from Winter's segment table (sum of segment inertias and parallel-axis
    terms): 0.37 m, I_H = 12.1 kg·m^2."""
    friction: float = 0.8
    """Shoe-plate friction coefficient. Estimate."""
    delay: float = 0.15
    """Neural feedback loop delay (s). Peterka (2002): 100-200 ms; the paper's 'human reaction'."""
    delay_spread: float = 0.02
    """Trial-to-trial spread (1 sigma) of the delay (s). Estimate."""
    intrinsic_stiffness: float = 0.91
    """Instant (muscle short-range) stiffness, in units of m g h per rad, acting on the change of the
    CoM since the state the delayed neural loop last saw. Loram & Lakie (2002): ~91 % of m g h."""
    intrinsic_damping: float = 0.05
    """Instant damping in units of m g h * s per rad. Estimate (intrinsic damping is weak)."""
    dcm_gain: float = 1.5
    """Delayed neural law on the extrapolated CoM (the DCM; Hof, Gazendam & Sinke, J Biomech 38 (2005);
    Hof, Hum Mov Sci 27 (2008)): the CoP is put k beyond the delayed DCM's error, p = xi_d + k (xi_d -
    xi_ref), which makes the DCM converge at omega k. k = 1.5: ~4.6 rad/s, stable with a 150 ms delay.
    Estimate."""
    lean_gain: float = 0.9
    """Pre-programmed reaction: the CoM reference moves against the perceived push by lean_gain *
    F h / (m g), i.e. 90 % of the lean that keeps the feet evenly loaded. Estimate."""
    lean_gain_spread: float = 0.1
    """Trial-to-trial spread (1 sigma) of lean_gain. Estimate."""
    lean_anticipation: float = 0.5
    """The lean follows the perceived force extrapolated this far ahead (s), F + T dF/dt: a building
    force is met by leaning early (anticipatory postural adjustment). Estimate."""
    lean_time_constant: float = 0.30
    """Low-pass time constant of the perceived force that drives the lean (s): sustained forces are
    leaned into, brief impacts barely (context dependence). Estimate."""
    resist_time_constant: float = 0.03
    """Low-pass time constant of the perceived force that the operator's CoP answers directly (s): the
    pre-programmed part of the reaction puts the CoP where it balances the felt force, p += F h/(m g).
    Estimate, of the order of the muscles' activation dynamics; with 50 ms the teacher held 0.4 N less on the
    500 ms pulse (docs/bc.md, "The teacher's ramp resistance")."""
    lean_release_time_constant: float = 0.05
    """Time constant of the same low-pass once the force the reflex path feels has fallen below it (s): a person
    who feels a held load give way lets go of the lean at once (the unloading response) instead of waiting for the
    neural loop and the slow filter. Without it the robot toppled at the release of held forces it had resisted
    (docs/bc.md, "The teacher's ramp resistance"). Equal to lean_time_constant: a symmetric lean. Estimate."""
    lean_margin: float = 0.07
    """How close to the edge of its support the operator lets its CoM lean (m): enough margin to catch the
    lean when the force disappears, within the reflex's reaction time (with a 50 ms release response; a
    symmetric lean needed 0.09). Estimate, chosen by the ramp-and-hold measurement in docs/bc.md."""
    moment_lean: float = 1.0
    """How much of the sustained felt moment the operator's CoP balances beside the felt force: the CoP moves by
    moment_lean * M / (m g), M smoothed and let go of as the lean's force is (the reflex path, ``lean_time_constant``,
    ``lean_release_time_constant``). A force F applied d above the CoM tips the body about its feet by F (h + d), so
    the CoP that holds it lies (F h + M) / (m g) from the CoM, not F h / (m g) (static equilibrium of the whole
    body; a person pulled at the shoulders resists further out on the feet than one pulled at the hips); below the
    CoM, M opposes the tipping and the CoP stays nearer. 0: the force alone (before issue 18; the teacher held
    1.15x frc_i's ramp-and-hold force 8 cm below the CoM). Chosen by the measurement in docs/bc.md, "The operator
    against moments". Estimate."""
    reflex_delay: float = 0.06
    """Latency of the automatic postural response to the felt force, the path that sets p_ff (s).
    Nashner (1977) and Horak & Nashner (1986): automatic postural responses start 90-100 ms after a
    perturbation; long-latency responses of the arms, which feel the BFI, from ~50 ms. Estimate 60 ms."""
    height_stiffness: float = 20000.0
    """Vertical leg stiffness while standing (N/m). Estimate."""
    height_damping: float = 2000.0
    """Vertical leg damping (N·s/m). Estimate."""
    trunk_stiffness: float = 400.0
    """Trunk-angle (hip strategy) stiffness about the CoM (N·m/rad). Estimate."""
    trunk_damping: float = 80.0
    """Trunk-angle damping (N·m·s/rad). Estimate."""
    cop_noise: float = 0.002
    """Motor noise: white noise on the commanded CoP (m, 1 sigma per 1.8 ms sample). Estimate."""
    sway_noise: float = 0.003
    """Motor noise: slow sway of the CoM reference (m, 1 sigma, low-passed at ``sway_filter_hz``). Estimate
    (quiet-standing sway of a few mm)."""
    sway_filter_hz: float = 0.5
    """Cut-off of the first-order low-pass that shapes the sway from white noise (Hz): quiet-standing sway
    has most of its power below 0.5 Hz (Collins & De Luca, Exp Brain Res 95 (1993)). Estimate."""

    @property
    def com_height(self) -> float:
        return self.com_height_ratio * self.height

    def without_variability(self) -> HumanParams:
        """The same operator with no motor noise (CoP noise, sway) and no trial-to-trial spread (delay,
        lean gain): a deterministic teacher, to measure how much of the cloning error is the teacher's
        own randomness (``bipedbc collect --operator-noise none``)."""
        return dataclasses.replace(self, cop_noise=0.0, sway_noise=0.0, delay_spread=0.0, lean_gain_spread=0.0)

    @property
    def inertia(self) -> float:
        return self.mass * (self.radius_of_gyration_ratio * self.height) ** 2


@dataclass(frozen=True)
class TeleopParams:
    """The Balance Feedback Interface loop (figure 4, equation 4)."""

    K: tuple[float, float, float] = (200.0, 700.0, 300.0)
    """DCM coupling gains [K_x, K_z, K_y] of equation 4 (N, N, N·m). The paper starts from
    [40, 80, 30], tuned by trial and error for its robot and operator. Here they are raised so that the
    robot's own DCM feedback, K * gamma, is about as stiff as the tuned FRC's (K_x gamma_x = 1111 N/m,
    K_z gamma_z = 1750 N/m, K_y gamma_y = 62 N·m/rad): a human's 150 ms reaction cannot catch a 100 ms
    pulse, so the robot-side term must. With the paper's K the robot lost a 20 N, 100 ms pulse (the
    trunk toppled past 20 deg) that FRC survives.

    The price is the trunk loop's delay margin. The DCM's rotational part is theta + T omega (T =
    DCM_TIME_CONSTANT, 0.2 s), so K_y gamma_y T is a damping on the trunk: 12.5 N·m·s/rad, twice FRC's 6.0,
    on the smallest inertia of the robot (0.089 kg·m^2). Two ticks of actuation latency make the trunk moment
    ring (6 N·m rms standing), three take the operator's 100 ms pulse from 32 to 18 N and its 1 s ramp-and-hold
    from 18 to 4 N, while FRC rings only from six ticks on. K_y = 225 with xi_R's y axis unfiltered
    (TELEOP_LATENCY_ROBUST) keeps the operator calm up to three ticks at 1 N of its own thresholds, but the
    nets cloned from it lose more than that on the nominal robot (pulses 1-2 N below frc, twice the angular
    jerk): the robot-side stiffness is what corrects the cloned references' errors, so it stays (docs/
    robustness.md, "Latency and the trunk loop")."""
    dcm_filter_hz: float = 40.0
    """Cut-off of a first-order low-pass on the robot DCM xi_R used in equation 4's K term (Hz; 0 =
    off), on the axes of ``dcm_filter_axes``. With the stiff K above, the unfiltered DCM's sensor noise made
    the standing joint-torque jitter 0.49 N·m, twice the calmness bound the FRC baselines are tuned under
    (0.25 N·m); at 40 Hz it is 0.235 N·m and the 100 ms-pulse and 1 s-ramp thresholds are unchanged (20 Hz
    cost 1 N)."""
    dcm_filter_axes: str = "xzy"
    """The axes of xi_R (of 'xzy') the low-pass acts on. The trunk's (y) needs it least (its noise is the gyro's
    through T, 0.05 N·m of moment) and loses most by it (its 4 ms of lag is half the trunk loop's delay margin):
    "xz" is part of the latency-robust coupling above."""
    external_force_filter_hz: float = 4.0
    """Bandwidth of the momentum observer that estimates the robot's external force and moment (Hz).
    Estimate (rejects sensor noise; time constant 40 ms)."""


OPERATOR_NOISE = ("literature", "none")
"""Synthetic operators: ``literature`` (HUMAN as documented) or ``none`` (HUMAN.without_variability())."""


def human_params(operator_noise: str = "literature") -> HumanParams:
    if operator_noise not in OPERATOR_NOISE:
        raise ConfigError(f"operator noise must be one of {OPERATOR_NOISE}, not {operator_noise!r}")
    return HUMAN if operator_noise == "literature" else HUMAN.without_variability()


ROBOT = RobotParams()
SIM = SimParams()
JOINT_TORQUE = JointTorqueParams()
SENSING = SensingParams()
THRESHOLDS = BalanceThresholds()
LIMIT = LimitParams()
HUMAN = HumanParams()
TELEOP = TeleopParams()
TELEOP_LATENCY_ROBUST = TeleopParams(K=(200.0, 700.0, 225.0), dcm_filter_axes="xz")
"""The coupling whose operator keeps its trunk calm under three ticks of actuation latency (TeleopParams.K), at
the cost measured in docs/robustness.md."""
TELEOP_OF_UNRECORDED_MODELS = TeleopParams(K=(200.0, 700.0, 300.0), dcm_filter_axes="xzy")
"""The equation-4 coupling of a model whose ``model.json`` does not record one (``coupling``): every model trained
before models recorded it, the shipped ones among them, was trained under this loop (a cloned controller runs the
coupling its demonstrations were collected with)."""

DCM_TIME_CONSTANT = (ROBOT.com_height / GRAVITY) ** 0.5
"""sqrt(h/g) of equation 3 with h the robot's nominal CoM height (s)."""
