"""The evaluation protocol: what the suite measures, as data. The constants of the pushes, the suite's
sizes (:class:`SuiteConfig`), the controllers as picklable specs, and the cases (one search or one episode
each) that :func:`build_cases` derives from a config. Nothing here runs an episode."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from bipedbc.control.bc.guard import WRENCH_BOUNDS, XI_REF_BOUNDS
from bipedbc.control.bc.model_dir import ModelDir
from bipedbc.control.coupling import named_coupling
from bipedbc.core.params import ROBOT
from bipedbc.evaluation.threshold import RECOVERY_TIME
from bipedbc.rollout.cache import digest
from bipedbc.rollout.controllers import entry, make_controller
from bipedbc.rollout.jerk import WINDOW as JERK_WINDOW
from bipedbc.sim.limit import reference_limit
from bipedbc.sim.pushes import Push, format_push, irregular_push, parse_push

PUSH_START = 1.0
"""When every evaluation push begins (s): the robot has stood still and BC's window is full."""
SERIES_COUNT = 3
"""Pulses in a series (the paper does not give its count)."""
SERIES_GAP = 0.4
"""Time from the end of one pulse of a series to the start of the next (s), the paper's 400 ms."""
IMPULSE_GRID = 0.1
"""Grid of the impulse search (N·s)."""
PAPER_JERK_AMPLITUDES = (21, 22, 23, 24, 25, 26, 27)
JERK_FRACTIONS = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
"""Jerk amplitudes beyond the paper's: these fractions of the 100 ms pulse's reference limit."""
FRONT_FRACTION = 0.7
"""Common amplitude of the resistance-smoothness front: this fraction of the 100 ms reference limit."""
IMPULSE_BINS = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0)
"""Impulse ranges (N·s) over which figure 15's jerk costs are averaged."""


POINTS = ((0.0, 0.1), (0.0, 0.05), None, (0.0, -0.08), (-0.11, 0.0), (0.11, 0.0))
"""Where the ``points`` part applies its pushes (trunk frame X:Z, m; None: the whole-body CoM): the top of the
trunk (where arms would attach), half-way up, the CoM, below it, and either side of the trunk origin."""
POINT_PUSHES = {
    "pulse_100ms": f"square:amp=1,width=0.1,start={PUSH_START:g}",
    "pulse_500ms": f"square:amp=1,width=0.5,start={PUSH_START:g}",
    "ramp_1s": f"ramp:peak=1,rise=1,hold=2,start={PUSH_START:g}",
    "ramp_2s": f"ramp:peak=1,rise=2,hold=2,start={PUSH_START:g}",
}
"""The pushes of the ``points`` part, at every point (the ramps also measure the CoM's sway during the hold)."""


def at_point(push: str, point: tuple[float, float] | None) -> str:
    """A push spec applied at ``point`` (None: unchanged, at the CoM)."""
    return push if point is None else f"{push},point={point[0]:g}:{point[1]:g}"


QUICK_SEEDS = 5
FULL_SEEDS = 10
"""Evaluation seeds ``bipedbc evaluate`` uses by default for the quick and the full suite."""


@dataclass
class SuiteConfig:
    controllers: tuple[str, ...] = ("frc", "frc_i", "bc", "teleop")
    model: str | None = None
    sensing: str = "realistic"
    seed: int = 0
    widths_ms: tuple[int, ...] = (180, 150, 100, 50, 10, 300, 500)
    series_widths_ms: tuple[int, ...] = (180, 150, 100, 50, 10, 300, 500)
    jerk_amplitudes: tuple[int, ...] = PAPER_JERK_AMPLITUDES
    jerk_fractions: tuple[float, ...] = JERK_FRACTIONS
    ramp_rises_s: tuple[float, ...] = (0.5, 1.0, 2.0)
    ramp_hold_s: float = 2.0
    family_size: int = 30
    impulse_sets: int = 10
    impulse_cases: int = 5
    parts: tuple[str, ...] = ("pulses", "jerk", "ramps", "front", "impulse")
    """The parts to run; ``points`` (pulses and ramps at POINTS) is run when asked for."""
    points: tuple[tuple[float, float] | None, ...] = POINTS
    point_pushes: tuple[str, ...] = tuple(POINT_PUSHES)
    """The shapes of POINT_PUSHES the ``points`` part runs at every point."""
    mismatch: str = ""
    """The simulated robot's mismatch (a canonical spec, :mod:`bipedbc.sim.mismatch`; '' nominal) in every case."""
    faults: str = ""
    """Faults injected into every episode (a canonical spec, :mod:`bipedbc.sim.faults`; '' none)."""
    coupling: str = "default"
    """teleop's equation-4 coupling (a name of :data:`~bipedbc.control.coupling.COUPLINGS`); a cloned controller runs
    the one its model records."""
    evaluation_seeds: tuple[int, ...] = ()
    """Every case is measured once per evaluation seed (sensor noise and bias, the operator's randomness);
    empty: the one seed ``seed``. ``seed`` also draws the irregular push set (impulse cases), a separate
    source of variation."""

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(self.evaluation_seeds) or (self.seed,)

    @staticmethod
    def quick(**kw) -> SuiteConfig:
        """The reduced suite: fewer widths, amplitudes, family members and impulse push sets; same code. An
        impulse set is an (evaluation seed, push set) pair: with the quick suite's 5 seeds, 10 sets of 5
        pushes each for Welch's test."""
        return SuiteConfig(widths_ms=(100, 500), series_widths_ms=(100,), jerk_amplitudes=(21, 24, 27),
                           jerk_fractions=(0.6, 0.8), ramp_rises_s=(1.0,), family_size=4, impulse_sets=2,
                           impulse_cases=5, **kw)


    @staticmethod
    def tiny(**kw) -> SuiteConfig:
        """Every part with one or two cases each: the end-to-end test of ``bipedbc reproduce --tiny``."""
        return SuiteConfig(widths_ms=(100,), series_widths_ms=(100,), jerk_amplitudes=(24,), jerk_fractions=(),
                           ramp_rises_s=(1.0,), family_size=2, impulse_sets=2, impulse_cases=1, **kw)



def controller_spec(name: str, model: str | None = None, mismatch: str = "", faults: str = "",
                    coupling: str = "default") -> dict:
    """A controller as the suite's cases carry it (picklable, part of every cache key), with the robot it runs on
    (``mismatch``) and the faults of its episodes when they are not the nominal ones, and teleop's coupling when it
    is not the default."""
    spec = {"name": name, "label": name}
    if name == "teleop" and coupling != "default":
        named_coupling(coupling)
        spec["options"] = {"coupling": coupling}
    if mismatch:
        spec["mismatch"] = mismatch
    if faults:
        spec["faults"] = faults
    if entry(name).needs_model:
        spec["model"] = str(model)
        spec["model_id"] = model_id(model)
        # part of the cache key, like the model: what the guard checks and its bounds
        spec["guard"] = ["predictions"] + [round(b, 6) for b in WRENCH_BOUNDS + XI_REF_BOUNDS]
    return spec


def model_id(model: str | Path) -> str:
    """Content hash of a bc model directory (so a cached episode never outlives its model)."""
    h = hashlib.sha256()
    for f in ModelDir(model).files():
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def build_controller(spec: dict, seed: int):
    return make_controller(spec["name"], model_dir=spec.get("model"), seed=seed, **spec.get("options", {}))


def spec_key(spec: dict) -> dict:
    return {k: v for k, v in spec.items() if k != "model"}



def episode_duration(push: Push) -> float:
    return max(push.end + RECOVERY_TIME, push.start + JERK_WINDOW + 0.05)



@dataclass
class Case:
    part: str
    kind: str  # "threshold" (1 N grid), "impulse" (0.1 N·s grid) or "jerk" (one episode)
    spec: dict
    push: str  # spec string (unit amplitude for searches, the amplitude itself for jerk)
    meta: dict = field(default_factory=dict)
    seed: int = 0
    """The evaluation seed: sensor noise and bias, the synthetic operator's randomness."""

    @property
    def key(self) -> str:
        """Names the case's result file: what it measures, and the code that measures it (rollout.cache)."""
        return digest(self.part, self.kind, spec_key(self.spec), self.push, self.meta, self.seed)



def square(width_ms: int, series: bool) -> str:
    w = width_ms / 1000
    s = f"square:amp=1,width={w:g},start={PUSH_START:g}"
    return s + (f",count={SERIES_COUNT},interval={w + SERIES_GAP:g}" if series else "")


def impulse_push(seed: int, set_index: int, case_index: int) -> tuple[str, int]:
    """The unit irregular push of one impulse case (random duration, trunk point, shape, direction)."""
    rng = np.random.default_rng([seed, 14, set_index, case_index])
    hx, _, hz = ROBOT.trunk_half_size
    point = (round(float(rng.uniform(-hx, hx)), 3), round(float(rng.uniform(-hz, hz)), 3))
    duration = round(float(rng.uniform(0.1, 0.5)), 3)
    p = irregular_push(1.0, duration, PUSH_START, int(rng.integers(0, 2**31 - 1)), point=point)
    return format_push(p), 1 if rng.random() < 0.5 else -1


def family_members(size: int) -> list[dict]:
    path = Path(__file__).with_name("frc_family.json")
    members = json.loads(path.read_text())["members"][:size]
    return [{"name": "frc_gains", "label": f"frc#{m['trial']}", "family": True, "trial": m["trial"],
             "options": {"gains": {"kp": m["kp"], "kd": m["kd"]}, "label": f"frc#{m['trial']}"}} for m in members]


def build_cases(cfg: SuiteConfig) -> list[Case]:
    """Every case of the suite, once per evaluation seed."""
    one = _cases_of_one_seed(cfg)
    return [replace(c, seed=s) for s in cfg.seeds for c in one]


def _cases_of_one_seed(cfg: SuiteConfig) -> list[Case]:
    specs = [controller_spec(c, cfg.model, cfg.mismatch, cfg.faults, cfg.coupling) for c in cfg.controllers]
    cases: list[Case] = []
    if "pulses" in cfg.parts:
        for series, widths in ((False, cfg.widths_ms), (True, cfg.series_widths_ms)):
            for w in widths:
                cases += [Case("pulses", "threshold", s, square(w, series), {"width_ms": w, "series": series})
                          for s in specs]
    lim100 = reference_limit(parse_push(square(100, False)))["reference_limit_N"]
    if "jerk" in cfg.parts:
        amps = sorted(set(cfg.jerk_amplitudes) | {int(round(f * lim100)) for f in cfg.jerk_fractions})
        for a in amps:
            cases += [Case("jerk", "jerk", s, f"square:amp={a},width=0.1,start={PUSH_START:g}") for s in specs]
    if "ramps" in cfg.parts:
        for rise in cfg.ramp_rises_s:
            push = f"ramp:peak=1,rise={rise:g},hold={cfg.ramp_hold_s:g},start={PUSH_START:g}"
            cases += [Case("ramps", "threshold", s, push, {"rise_s": rise}) for s in specs]
    if "front" in cfg.parts:
        amp = int(round(FRONT_FRACTION * lim100))
        for s in [{**m, **{k: v for k, v in specs[0].items() if k in ("mismatch", "faults")}}
                  for m in family_members(cfg.family_size)] + specs:
            cases.append(Case("front", "threshold", s, square(100, False)))
            cases.append(Case("front", "jerk", s, f"square:amp={amp},width=0.1,start={PUSH_START:g}"))
    if "points" in cfg.parts:
        for point in cfg.points:
            for shape in cfg.point_pushes:
                push = POINT_PUSHES[shape]
                cases += [Case("points", "threshold", s, at_point(push, point),
                               {"point": None if point is None else list(point), "shape": shape,
                                "sway": push.startswith("ramp")}) for s in specs]
    if "impulse" in cfg.parts:
        for i in range(cfg.impulse_sets):
            for j in range(cfg.impulse_cases):
                push, sign = impulse_push(cfg.seed, i, j)
                cases += [Case("impulse", "impulse", s, push, {"set": i, "case": j, "sign": sign}) for s in specs]
    return cases


