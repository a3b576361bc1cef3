"""The synthetic human operator: a frontal-plane standing person on the BFI force plate.

Body: a rigid body of mass m_H and inertia I_H with CoM (x, z) and orientation theta, on two feet
d_H apart; the force plate measures the ground reaction force (F_x, F_z) and its centre of pressure p.
Equations of motion (integrated at the robot's 1.8 ms period, in lockstep with it):

    m x''      = F_x + F_fb          (F_fb: the BFI arms' force on the trunk)
    m z''      = F_z - m g
    I theta''  = M_y + M_fb          (M_y by equation 2 from F, p and the CoM)

Balance behaviour, after the motor-control literature the paper cites (parameters and sources in
:class:`bipedbc.core.params.HumanParams`):

- the CoP follows a *delayed* neural law on the extrapolated CoM (the DCM xi = x + dx sqrt(h/g);
  Hof et al. 2005; delay ~150 ms, Peterka 2002), p = xi_d + k (xi_d - x_ref), plus an *instant*
  intrinsic part (muscle short-range stiffness and damping, Loram & Lakie 2002) that resists the change
  of the CoM since the state the neural loop last saw: K_i (x - x_d) + B_i (dx - dx_d);
- the *pre-programmed, context-dependent* reaction of an experienced operator to the perceived BFI
  force F (delayed): the CoP goes where it balances the felt force, p_ff = F_fast h / (m g), and the
  CoM reference moves against the push, x_ref = -lean_gain * (F_slow + T_a dF_slow/dt) h / (m g), up
  to a margin from the edge of the support: the person leans into the force, early when it builds
  up, instead of returning to a fixed upright posture. F_slow is low-passed (0.3 s) so that sustained
  forces are leaned into and brief impacts barely are; when the force gives way, the lean follows the faster
  reflex path down (50 ms): the person lets go of it before the neural loop would (the unloading response);
- a hip-strategy moment -K_theta theta - B_theta dtheta, realised by tilting the GRF (equation 2);
- motor noise on the CoP and a slow sway of the reference; trial-to-trial spread of the delay and of
  the lean gain (seeded), so that demonstrations vary like a person's.
"""

from __future__ import annotations

import math

import numpy as np

from bipedbc.control.scaling import moment_at_com
from bipedbc.core.filters import lowpass_gain
from bipedbc.core.ops import SlotBlocks, join, joined, rows_of
from bipedbc.core.params import GRAVITY, HUMAN, SIM, HumanParams
from bipedbc.teleop.operator import BFIFeedback, OperatorOutput


def body_step(p: HumanParams, x, vx, z, vz, th, om, cop, force_x, moment_y, dt: float, z_ref=None, th_ref=None):
    """One control period of the operator's body on the force plate, for a centre of pressure ``cop`` within its
    feet (m) and the BFI arms' force and moment on its trunk: the plate's reaction (F_x, F_z) and M_y at the CoM
    (equation 2), then the body's motion. The legs hold the CoM at ``z_ref`` (default: its standing height) and
    the hip strategy the trunk at ``th_ref`` (default upright). Returns (F_x, F_z, M_y, x, vx, z, vz, th, om);
    scalars or arrays alike."""
    m, g = p.mass, GRAVITY
    h = p.com_height if z_ref is None else z_ref
    many = isinstance(z, np.ndarray)  # B operators in arrays, or one in floats (the console's, every 1.8 ms)
    fz = m * g - p.height_stiffness * (z - h) - p.height_damping * vz
    fz = np.where(fz >= 0.0, fz, 0.0) if many else (fz if fz >= 0.0 else 0.0)
    # hip strategy: a moment about the CoM, realised by tilting the GRF (equation 2)
    m_hip = -p.trunk_stiffness * (th if th_ref is None else th - th_ref) - p.trunk_damping * om
    fx = (fz * (x - cop) - m_hip) / z
    lim = p.friction * fz
    fx = np.minimum(np.maximum(fx, -lim), lim) if many else min(max(fx, -lim), lim)
    my = moment_at_com(fx, fz, cop, x, z)
    # integrate (semi-implicit Euler; the body's time scales are >> 1.8 ms)
    vx = vx + dt * (fx + force_x) / m
    x = x + dt * vx
    vz = vz + dt * (fz - m * g) / m
    z = z + dt * vz
    om = om + dt * (my + moment_y) / p.inertia
    th = th + dt * om
    return fx, fz, my, x, vx, z, vz, th, om


class SyntheticHumans:
    """B synthetic operators in lockstep, one seeded generator each (the trial-to-trial spread and the noise):
    feedback force and moment (B,) in, W_H (B, 3), xi_H (B, 3) and the logged signals ((B,) each) out. Operator
    i behaves exactly as a :class:`SyntheticHuman` with ``seeds[i]`` (the same draws, the same arithmetic)."""

    _CHUNK = 4096

    def __init__(self, params: HumanParams = HUMAN, seeds=(0,)):
        self.p = params
        self.seeds = list(seeds)
        self.dt = SIM.control_period
        self.h = params.com_height
        self.m = params.mass
        self.I = params.inertia
        self.T = math.sqrt(self.h / GRAVITY)
        self.half = params.foot_distance / 2
        self.lean_max = self.half - params.lean_margin
        # slow sway: white noise through a first-order low-pass, scaled to sway_noise (1 sigma)
        self._sway_gain = lowpass_gain(params.sway_filter_hz, self.dt)
        a = self._sway_gain
        self._sway_input = params.sway_noise / math.sqrt(a / (2 - a))
        # the felt force, smoothed twice for the lean (impacts barely count), once for the fast reflex: first-order
        # low-passes with time constants (gain dt / tau per tick)
        self._lean_gain_lp = self.dt / params.lean_time_constant
        self._release_gain_lp = self.dt / params.lean_release_time_constant
        self._fast_gain_lp = self.dt / params.resist_time_constant
        self.reset()

    def reset(self) -> tuple:
        p, n = self.p, len(self.seeds)
        self.rngs = [np.random.default_rng(s) for s in self.seeds]
        draws = [(r.normal(p.delay, p.delay_spread), r.normal(p.lean_gain, p.lean_gain_spread)) for r in self.rngs]
        self.delay = np.maximum(0.08, np.array([d[0] for d in draws]))
        self.lean_gain = np.maximum(0.0, np.array([d[1] for d in draws]))
        self._n = np.maximum(1, np.round(self.delay / self.dt).astype(int))
        self._n_reflex = np.minimum(self._n, max(1, int(round(p.reflex_delay / self.dt))))
        self._L = int(self._n.max()) + 1
        self._hist = np.zeros((n, self._L, 4))  # (x, vx, felt force, felt moment) of tick t at t mod L
        self._k = np.zeros(n, dtype=int)  # each operator's tick (operators that joined later are at ticks of their own)
        self._rows = np.arange(n)
        z = np.zeros(n)
        self.x, self.vx, self.z, self.vz, self.th, self.om = z, z, z + self.h, z, z, z
        self._sway = self._force_lp = self._force_lp2 = self._force_fast = self._moment_lp = z
        self.x_ref = self.cop = z
        self.fx, self.fz, self.my = z, z + self.m * GRAVITY, z
        self._noise = SlotBlocks([np.zeros((n, self._CHUNK, 2))])
        self._i = np.full(n, self._CHUNK)  # each operator's next draw in its chunk
        self._fresh = 0  # ticks until some operator's chunk runs out
        return self.output(z, z)

    def keep(self, idx) -> None:
        """Keep operators ``idx`` (the episodes still running)."""
        self.seeds = [self.seeds[i] for i in idx]
        self.rngs = rows_of(self.rngs, idx)
        for name in self._ROW_STATE + ("_hist",):
            v = getattr(self, name)
            if v is not None:
                setattr(self, name, v[idx])
        self._noise.keep(idx)
        self._rows = np.arange(len(idx))

    _ROW_STATE = ("delay", "lean_gain", "_n", "_n_reflex", "x", "vx", "z", "vz", "th", "om", "_sway", "_force_lp",
                  "_force_lp2", "_force_fast", "_moment_lp", "x_ref", "cop", "fx", "fz", "my", "_k", "_i")

    def join(self, other: SyntheticHumans, idx) -> None:
        """Append copies of operators ``idx`` of ``other`` (at ticks of their own). Their perception histories are
        laid out on this batch's ring length (the longest delay of either)."""
        idx = np.asarray(idx, dtype=int)
        L = max(self._L, other._L)
        mine, theirs = _relaid(self._hist, self._k, self._L, L), _relaid(other._hist[idx], other._k[idx], other._L, L)
        self.seeds = self.seeds + [other.seeds[i] for i in idx]
        self.rngs = joined(self.rngs, other.rngs, idx)
        join(self, other, idx, self._ROW_STATE)
        self._noise.join(other._noise, idx)
        self._hist, self._L = np.concatenate([mine, theirs]), L
        self._rows = np.arange(len(self.seeds))
        self._fresh = int(self._CHUNK - self._i.max())

    def output(self, force_x, moment_y) -> tuple:
        """(W_H (B, 3), xi_H (B, 3), signals) now, with the feedback that acted (for the log)."""
        T = self.T
        wrench = np.stack((self.fx, self.fz, self.my), axis=1)
        dcm = np.stack((self.x + T * self.vx, self.z + T * self.vz, self.th + T * self.om), axis=1)
        signals = {"human_com_x": self.x, "human_com_z": self.z, "human_angle": self.th, "human_cop_x": self.cop,
                   "human_x_ref": self.x_ref, "bfi_force_x": force_x, "bfi_moment_y": moment_y}
        return wrench, dcm, signals

    def _draw(self) -> None:
        """Standard normal draws for the next _CHUNK ticks of each operator whose chunk is used up (per tick: sway,
        then CoP noise)."""
        for r in np.flatnonzero(self._i >= self._CHUNK):
            self._noise.blocks[0][self._noise.slot[r]] = self.rngs[r].standard_normal((self._CHUNK, 2))
            self._i[r] = 0
        self._fresh = int(self._CHUNK - self._i.max())

    def _lean_filter(self, f_d, f_reflex) -> tuple:
        """The felt force smoothed twice for the lean. It builds up with the neural loop's delay and the lean's
        time constant; once the force the reflex path feels has fallen below the smoothed one (a held load given
        way), the lean follows that faster signal with the release time constant instead."""
        g, lp, lp2 = self._lean_gain_lp, self._force_lp, self._force_lp2
        if self._release_gain_lp == g:
            lp = lp + g * (f_d - lp)
            return lp, lp2 + g * (lp - lp2)
        r = self._release_gain_lp
        released = np.abs(f_reflex) < np.abs(lp)
        lp = lp + np.where(released, r, g) * (np.where(released, f_reflex, f_d) - lp)
        return lp, lp2 + np.where(np.abs(lp) < np.abs(lp2), r, g) * (lp - lp2)

    def step(self, force_x: np.ndarray, moment_y: np.ndarray) -> tuple:
        p, m, h, dt = self.p, self.m, self.h, self.dt
        g = GRAVITY
        if self._fresh <= 0:
            self._draw()
        rows = self._rows
        noise = self._noise.blocks[0][self._noise.slot, self._i]
        self._i = self._i + 1
        self._fresh -= 1
        # delayed perception: own state and the force the arms apply, tau seconds ago (the felt force
        # also along the faster reflex path)
        k, L = self._k, self._L
        old = self._hist[rows, (k - self._n) % L]
        x_d, vx_d, f_d = old[:, 0], old[:, 1], old[:, 2]
        reflex = self._hist[rows, (k - self._n_reflex) % L]
        f_reflex = reflex[:, 2]
        self._hist[rows, k % L] = np.stack((self.x, self.vx, force_x, moment_y), axis=1)
        self._k = k + 1
        # pre-programmed lean into a sustained perceived force (low-passed: impacts barely count)
        self._force_lp, self._force_lp2 = force_lp, force_lp2 = self._lean_filter(f_d, f_reflex)
        if p.moment_lean != 0.0:  # the sustained felt moment, smoothed and let go of as the lean is
            m_reflex, lp = reflex[:, 3], self._moment_lp
            released = np.abs(m_reflex) < np.abs(lp)
            self._moment_lp = lp + np.where(released, self._release_gain_lp, self._lean_gain_lp) * (m_reflex - lp)
        self._force_fast = force_fast = self._force_fast + self._fast_gain_lp * (f_reflex - self._force_fast)
        self._sway = sway = self._sway + self._sway_gain * ((0.0 + self._sway_input * noise[:, 0]) - self._sway)
        rate = (force_lp - force_lp2) / p.lean_time_constant  # smooth d/dt of the felt force
        lean = -self.lean_gain * (force_lp + p.lean_anticipation * rate) * h / (m * g)
        self.x_ref = xr = np.minimum(np.maximum(lean + sway, -self.lean_max), self.lean_max)
        # CoP: delayed neural DCM law + instant intrinsic resistance to change + felt-force balance + noise
        xi_d = x_d + self.T * vx_d
        balance = force_fast * h + p.moment_lean * self._moment_lp  # _moment_lp stays 0 when moment_lean is 0
        cop = (xi_d + p.dcm_gain * (xi_d - xr) + balance / (m * g)
               + p.intrinsic_stiffness * (self.x - x_d) + p.intrinsic_damping * (self.vx - vx_d)
               + (0.0 + p.cop_noise * noise[:, 1]))
        cop = np.minimum(np.maximum(cop, -self.half), self.half)
        (self.fx, self.fz, self.my, self.x, self.vx, self.z, self.vz, self.th, self.om) = body_step(
            p, self.x, self.vx, self.z, self.vz, self.th, self.om, cop, force_x, moment_y, dt)
        self.cop = cop
        return self.output(force_x, moment_y)


def _relaid(hist: np.ndarray, k: np.ndarray, L: int, to: int) -> np.ndarray:
    """Perception histories (B, L, 4), tick t of row i at t mod L, laid out on a ring of ``to`` >= L ticks: the last
    L - 1 ticks before each row's tick ``k[i]`` (all a delay of at most L - 1 ticks reads)."""
    if to == L:
        return hist
    out = np.zeros((len(hist), to, 4))
    back = k[:, None] - np.arange(1, L)[None, :]
    rows = np.arange(len(hist))[:, None]
    out[rows, back % to] = hist[rows, back % L]
    return out


class SyntheticHuman:
    """One synthetic operator (a :class:`SyntheticHumans` of one) behind the :class:`Operator` interface."""
    name = "human"

    def __init__(self, params: HumanParams = HUMAN, seed: int = 0):
        self.p = params
        self.seed = seed
        self.T = math.sqrt(params.com_height / GRAVITY)
        self.all = SyntheticHumans(params, (seed,))

    STATE = ("x", "vx", "z", "vz", "th", "om", "cop", "x_ref", "fx", "fz", "my", "delay", "lean_gain")
    """The operator's state and trial parameters, read as floats (``human.x``, ``human.delay``, ...)."""

    def __getattr__(self, name: str):
        if name in SyntheticHuman.STATE:
            return float(getattr(self.all, name)[0])
        raise AttributeError(name)

    def _one(self, out: tuple) -> OperatorOutput:
        wrench, dcm, signals = out
        a = self.all
        return OperatorOutput(wrench[0], dcm[0], float(a.vx[0]), float(a.om[0]),
                              {k: float(np.asarray(v).reshape(-1)[0]) for k, v in signals.items()})

    def reset(self) -> OperatorOutput:
        return self._one(self.all.reset())

    def step(self, feedback: BFIFeedback) -> OperatorOutput:
        return self._one(self.all.step(np.array([feedback.force_x]), np.array([feedback.moment_y])))
