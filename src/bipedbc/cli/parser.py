"""The parser of the ``bipedbc`` command line: one function per command. Every option carries its units."""

from __future__ import annotations

import argparse
from pathlib import Path

from bipedbc import __version__
from bipedbc.control.coupling import COUPLINGS
from bipedbc.core.errors import ConfigError
from bipedbc.core.params import OPERATOR_NOISE
from bipedbc.data.push_limits import PUSH_LIMITS
from bipedbc.learning.config import MAX_LEAD_MS, check_lead_ms
from bipedbc.rollout.controllers import controller_names
from bipedbc.sim.faults import KINDS, FaultError, format_fault, parse_faults
from bipedbc.sim.mismatch import KEYS, ROBOTS, MismatchError, parse_mismatch
from bipedbc.sim.pushes import PushSpecError, parse_push
from bipedbc.sim.sensing import SENSING_CONDITIONS

CONTROLLERS = controller_names()

PUSH_HELP = (
    "push spec, repeatable (forces add up). Forms: square:amp=N,width=S,start=S[,count=K,interval=S] | "
    "ramp:peak=N,rise=S,hold=S,start=S | irregular:impulse=NS,duration=S,start=S,seed=K; "
    "optional point=X:Z (trunk frame, m; default: the whole-body CoM). Units: N, s, N*s."
)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def push_arg(spec: str):
    try:
        return parse_push(spec)
    except PushSpecError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def mismatch_arg(spec: str) -> str:
    """A mismatch spec, checked and made canonical (``--mismatch``)."""
    try:
        return parse_mismatch(spec).spec()
    except MismatchError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _robot_options(p: argparse.ArgumentParser, faults: bool = True) -> None:
    """--robot, --mismatch (and --fault): the robot the episodes run on, and what goes wrong on it."""
    p.add_argument("--robot", choices=ROBOTS, default="nominal",
                   help="nominal: the robot the controllers were designed for; hardware: a hardware-like variant "
                        "with several plausible mismatches at once (values and sources in docs/robustness.md; "
                        "--mismatch overrides its keys). Default: nominal")
    p.add_argument("--mismatch", type=mismatch_arg, default="", metavar="KEY=VALUE,...", help=MISMATCH_HELP)
    if faults:
        p.add_argument("--fault", type=fault_arg, default="", metavar="KIND[:ARG]@TIME,...",
                       help=FAULT_HELP + " (times from the episode's start)")


def _push_limits_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--push-limits", choices=tuple(PUSH_LIMITS), default="nominal",
                   help="what each demonstration push's amplitude is a fraction of: the nominal robot's reference "
                        "limits, (robot) those of the robot the episode runs on (--randomise, --mismatch), or "
                        "(robot-pulses) the robot's own for pulses, series and irregular pushes and the nominal "
                        "robot's for ramps; recorded in the dataset header (docs/robustness.md). Default: nominal")


def _coupling_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--coupling", choices=tuple(COUPLINGS), default="default",
                   help=f"equation 4's robot-side coupling of {what}: default (K_y 300, xi_R filtered on every "
                        "axis) or latency-robust (K_y 225, the trunk axis unfiltered: calm under three ticks of "
                        "actuation latency, at a cost to its clones on the nominal robot; docs/robustness.md). "
                        "A cloned controller always runs the coupling its model records. Default: default")


def fault_arg(spec: str) -> str:
    """A fault spec, checked and made canonical (``--fault``)."""
    try:
        return ",".join(format_fault(f) for f in parse_faults(spec))
    except FaultError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


FAULT_HELP = ("inject faults: KIND[:ARG]@TIME,... with kinds " + ", ".join(KINDS)
              + " (for example nan@1.2,freeze:20@1.5; grammar in docs/robustness.md). Default: none")


MISMATCH_HELP = ("the simulated robot differs from the controllers' model of it: KEY=VALUE,... with keys "
                 + ", ".join(KEYS) + " (units and ranges in docs/robustness.md). Default: none")


def positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not x > 0 or x != x or x == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return x


def width_list(text: str) -> tuple[int, ...]:
    """``100,500``: pulse widths in whole milliseconds (``--widths``)."""
    try:
        widths = tuple(int(w) for w in text.split(",") if w.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected widths in whole ms like 100,500, got {text!r}") from None
    if not widths or any(not 1 <= w <= 5000 for w in widths):
        raise argparse.ArgumentTypeError(f"expected widths in 1..5000 ms, got {text!r}")
    return widths


def _ensemble_count(text: str) -> int:
    """``--ensemble``: models per round, 1 to 16."""
    try:
        k = int(text)
    except ValueError:
        k = 0
    if not 1 <= k <= 16:
        raise argparse.ArgumentTypeError(f"expected a number of models per round from 1 to 16, got {text!r}")
    return k


def _w_lead(text: str) -> float:
    """``--w-lead``: a lead in ms (learning.config.check_lead_ms)."""
    try:
        return check_lead_ms(float(text))
    except (ValueError, ConfigError):
        raise argparse.ArgumentTypeError(f"expected a lead in ms from 0 to {MAX_LEAD_MS:g}, got {text!r}") from None


def seed_list(text: str) -> tuple[int, ...]:
    """``0-4`` (a range, both ends included), ``0,3,7`` (a list), or one seed: distinct non-negative integers."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part[1:]:
                lo, hi = part.split("-", 1)
                if int(hi) < int(lo):
                    raise ValueError
                seeds += range(int(lo), int(hi) + 1)
            else:
                seeds.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds as 0-4, 0,3,7 or 5, got {text!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds) or len(seeds) > 1000:
        raise argparse.ArgumentTypeError(f"expected distinct non-negative seeds (at most 1000), got {text!r}")
    return tuple(seeds)


def labelled_paths(items: str | list[str], option: str, what: str = "FILE") -> dict[str, Path]:
    """``LABEL=PATH`` items, in order: one comma-separated string (``--results a=X,b=Y``) or a list of items
    (positional arguments). One rule for every script that compares runs side by side: an item without a label or
    a path, or a label given twice (its run would replace the first), is a one-line ConfigError naming ``option``."""
    parts = items.split(",") if isinstance(items, str) else list(items)
    out: dict[str, Path] = {}
    for item in parts:
        label, eq, path = item.partition("=")
        if not eq or not label.strip() or not path.strip():
            raise ConfigError(f"{option}: {item!r} is not LABEL={what}")
        if label in out:
            raise ConfigError(f"{option}: the label {label!r} is given twice")
        out[label] = Path(path)
    if not out:
        raise ConfigError(f"{option}: expected at least one LABEL={what}")
    return out


def positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {n}")
    return n


def _sensing(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sensing", choices=SENSING_CONDITIONS, default="realistic",
                   help="sensor condition: realistic (noise, bias, quantisation, 1-tick latency) or ideal. "
                        "Default: realistic")


def _workers(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=positive_int, default=2, help="worker processes. Default: 2")


def _cluster(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cluster", default=None, metavar="ray|auto|ray://HOST:PORT|HOST:PORT",
                   help="run the jobs as Ray tasks (docs/scaling.md): 'ray' starts a local Ray (or joins "
                        "RAY_ADDRESS), 'auto' joins the cluster running here, an address joins that one. Default: "
                        "the local process pool (--workers), or 'ray' if RAY_ADDRESS is set")


def _episode_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default="frc", choices=CONTROLLERS,
                   help="balance controller: frc (PD to the fixed upright reference), frc_i (with integral "
                        "action on CoM x), teleop (an operator through the Balance Feedback Interface, "
                        "equation 4) or bc (the behaviour-cloned controller; needs --model). Default: frc")
    p.add_argument("--push", action="append", type=push_arg, default=[], metavar="SPEC", help=PUSH_HELP)
    p.add_argument("--duration", type=positive_float, default=4.0, help="episode length (s). Default: 4")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and biases. Default: 0")
    _sensing(p)
    p.add_argument("--model", type=Path, default=None,
                   help="model directory of --controller bc: holds dcm/ and w/ (bipedbc train --net both)")
    p.add_argument("--operator", default="human", metavar="human|FILE",
                   help="operator of --controller teleop: 'human' (the synthetic human, seeded by --seed) or "
                        "a recorded operator to replay (CSV/HDF5, schema in docs/teleop.md). Default: human")
    p.add_argument("--video", type=Path, default=None, metavar="FILE.mp4",
                   help="also render the episode offscreen to this MP4 (needs MUJOCO_GL=egl or osmesa)")
    _robot_options(p)


def _add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="run one episode and write summary, time series and figure",
                       description="Run one episode at the 1.8 ms control period and write DIR/summary.json, "
                                   "DIR/timeseries.csv (columns in docs/timeseries.md) and DIR/episode.png.")
    _episode_options(p)
    _coupling_option(p, "--controller teleop")
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument("--no-figure", action="store_true", help="skip the PNG figure")
    p.add_argument("--full", action="store_true",
                   help="simulate the whole duration even after balance is lost (default: stop 0.5 s after)")


def _add_view(sub) -> None:
    p = sub.add_parser("view", help="open MuJoCo's interactive viewer on an episode (needs a display)",
                       description="Simulate an episode, then replay it in MuJoCo's passive viewer in real time.")
    _episode_options(p)
    _coupling_option(p, "--controller teleop")


def _add_limit(sub) -> None:
    p = sub.add_parser("limit", help="reference limit of a push for a robot with both point feet planted",
                       description="Largest amplitude (N) of the push's shape that the idealised robot "
                                   "(inverted pendulum, CoP anywhere between the feet, no stepping) survives, "
                                   "and the static bounds without and with lean. Assumptions in the output.")
    p.add_argument("--push", action="append", type=push_arg, required=True, metavar="SPEC", help=PUSH_HELP)
    p.add_argument("--json", action="store_true", help="print JSON only")


def _add_threshold(sub) -> None:
    p = sub.add_parser("threshold", help="first amplitudes (1 N grid) with foot slip and with loss of foot contact",
                       description="For each push shape, raise the amplitude on a 1 N grid (bracketing and "
                                   "bisection, same answer as the paper's linear scan) until a foot loses contact; "
                                   "report that amplitude, the first with foot slip, and both as fractions of the "
                                   "push's reference limit. The spec's own amplitude is ignored.")
    p.add_argument("--controller", default="frc", choices=CONTROLLERS, help="Default: frc")
    _coupling_option(p, "--controller teleop")
    p.add_argument("--push", action="append", type=push_arg, required=True, metavar="SPEC", help=PUSH_HELP)
    _sensing(p)
    p.add_argument("--seed", type=int, default=0, help="sensor seed. Default: 0")
    p.add_argument("--model", type=Path, default=None, help="model directory of a learned controller")
    _robot_options(p)
    p.add_argument("--json", action="store_true", help="print JSON only")


def _add_demo(sub) -> None:
    p = sub.add_parser("demo", help="the headline in under a minute: bc beside frc and frc_i on a pulse and a ramp",
                       description="Runs the shipped cloned controller (bc), frc and frc_i against a 100 ms pulse near "
                                   "the reference limit and a 1 s ramp-and-hold force; writes every episode's files "
                                   "(and an MP4 with the push as an arrow where offscreen GL works, MUJOCO_GL=egl) "
                                   "under OUT and prints the table (OUT/demo.json).")
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory. Default: runs/demo")
    _sensing(p)
    p.add_argument("--seed", type=int, default=0, help="Default: 0")
    p.add_argument("--model", default="pretrained", help="bc model directory. Default: pretrained")
    p.add_argument("--no-video", action="store_true", help="skip the MP4s")
    _workers(p)


def _add_collect(sub) -> None:
    p = sub.add_parser("collect", help="collect teleoperated demonstrations into an HDF5 dataset",
                       description="Episodes of random pushes (random amplitude and direction, each after the "
                                   "robot recovered from the last) balanced by the synthetic operator through "
                                   "the BFI; acquisition halts at balance loss and only the part before the "
                                   "losing push is kept. Written episode by episode (an interrupted file is "
                                   "valid); --resume continues it. Layout in docs/dataset.md.")
    p.add_argument("--episodes", type=positive_int, required=True, help="number of episodes in the finished file")
    p.add_argument("--out", type=Path, required=True, help="dataset file (.h5); refused if it exists without --resume")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (pushes, operator variation, noise). Default: 0")
    _workers(p)
    _cluster(p)
    p.add_argument("--pushes", choices=("paper", "mixed"), default="mixed",
                   help="paper: 180 ms square waves at the CoM; mixed: squares 50-600 ms, series, ramp-and-hold, "
                        "irregular pushes at random trunk points. Default: mixed")
    _sensing(p)
    p.add_argument("--resume", action="store_true", help="continue an interrupted file (or add episodes to it)")
    p.add_argument("--dagger-model", type=Path, default=None, metavar="DIR",
                   help="DAgger: run the bc model DIR in the loop with the synthetic operator as shadow labeller "
                        "(new episodes only; use with --resume and a larger --episodes to add a round to a file)")
    p.add_argument("--beta", type=float, default=0.5,
                   help="DAgger blend: W_D = beta W_D(operator) + (1 - beta) W_D(bc). Default: 0.5")
    p.add_argument("--operator-noise", choices=OPERATOR_NOISE, default="literature",
                   help="literature: the synthetic human's motor noise and trial-to-trial spread as documented "
                        "(params.HumanParams); none: a deterministic operator, to measure how much of the cloning "
                        "error is the teacher's own randomness (docs/learning.md). Default: literature")
    p.add_argument("--batch", type=positive_int, default=None,
                   help="episodes advanced together in one job (the batched engine); the file and the progress bar "
                        "advance a job at a time. Default: the collection's own batch (data/collect.py BATCH)")
    _robot_options(p, faults=False)
    _push_limits_option(p)
    _coupling_option(p, "the teleoperated loop (a DAgger episode's operator runs its model's), recorded in the "
                        "dataset's header")
    p.add_argument("--randomise", action="store_true",
                   help="every episode on a robot of its own, each mismatch key drawn uniformly from its grid range "
                        "(docs/robustness.md) with the episode's seed; the draw is stored in the episode's "
                        "'mismatch' attribute. Not with --mismatch or --robot hardware")


def _add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="the evaluation suite (pulses, jerk, ramps, FRC front, impulses) -> report",
                       description="Section 3 of the paper and beyond, for the given controllers: square-pulse "
                                   "thresholds (figure 13), jerk costs (table 4), ramp-and-hold forces, the FRC "
                                   "family's resistance-smoothness front, impulse thresholds against irregular "
                                   "pushes (figures 14-15). Writes OUT/results.json (schema in docs/evaluation.md), "
                                   "OUT/report.md and PNG figures. Finished episodes are cached in OUT/episodes: "
                                   "rerun the same command to resume.")
    p.add_argument("--controllers", default="frc,frc_i,bc,teleop",
                   help="comma-separated, from " + ", ".join(CONTROLLERS) + ". Default: frc,frc_i,bc,teleop")
    p.add_argument("--model", default=None,
                   help="bc model directory, or 'pretrained' (shipped with the package; 'pretrained-student': "
                        "the small model distilled from it)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    _sensing(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the irregular push set (impulse cases), and the first "
                                                        "evaluation seed by default. Default: 0")
    p.add_argument("--eval-seeds", type=seed_list, default=None, metavar="SEEDS",
                   help="evaluation seeds (sensor noise and bias, the synthetic operator's randomness): every case "
                        "runs once per seed, thresholds are reported as median, 95 %% interval and pooled 50 %% "
                        "amplitude, goals get verdicts. 0-4, 0,3,7 or one seed. Default: 5 seeds from --seed with "
                        "--quick, 10 for the full suite")
    _workers(p)
    _cluster(p)
    p.add_argument("--quick", action="store_true", help="reduced suite (fewer widths and cases, same code paths)")
    p.add_argument("--batch", type=positive_int, default=None,
                   help="episodes advanced together per worker (the batched engine: one controller and network "
                        "call per tick for all of them); 1: one at a time, the same answers. Default: the "
                        "suite's own batch (evaluation/suite.py DEFAULT_BATCH, 128)")
    p.add_argument("--parts", default="pulses,jerk,ramps,front,impulse",
                   help="comma-separated subset of pulses,jerk,ramps,front,impulse,points (points: 100 and 500 ms "
                        "pulses and 1 s and 2 s ramp-and-hold forces at six points of the trunk, with the CoM's sway "
                        "during the hold; docs/evaluation.md). Default: pulses,jerk,ramps,front,impulse")
    p.add_argument("--widths", type=width_list, default=None, metavar="MS,...",
                   help="pulse widths of the pulses part (ms): single pulses of these "
                        "widths, series of those among them the suite also runs as series. Default: the suite's")
    _robot_options(p)
    _coupling_option(p, "the teleop baseline")
    p.add_argument("--robustness", action="store_true",
                   help="instead of the suite: every single mismatch of the grid at its low and high value, and the "
                        "hardware variant, for every controller: the 100 ms and 500 ms pulse thresholds, the 1 s "
                        "ramp-and-hold peak and the standing torque jitter as fractions of the controller's own "
                        "nominal value -> OUT/robustness.json, robustness.md, robustness.png (docs/robustness.md)")
    p.add_argument("--variants", default=None, metavar="KEY,...",
                   help="with --robustness: only these mismatch keys (the nominal robot and the hardware variant "
                        "always run). Default: every key")
    p.add_argument("--measures", default=None, metavar="NAME,...",
                   help="with --robustness: only these of pulse_100ms_N, pulse_500ms_N, ramp_1s_N, jitter_Nm. "
                        "Default: all four")


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="controller tick times, real-time factors and evaluation throughput",
                       description="A benchmark, not a test: FRC and BC tick times (median, p99) in the closed loop "
                                   "over a 4 s episode with pushes on one thread, the real-time factor of one "
                                   "episode each, the physics-only rate (the same kind of episode replayed through "
                                   "mj_step alone) and each controller's ratio to it, and evaluation episodes per "
                                   "second for batch sizes 1, 8, 64, 256 and 1 and 2 workers. Prints a table and the "
                                   "JSON (--json: the JSON only).")
    p.add_argument("--model", default="pretrained", help="bc model directory or 'pretrained'. Default: pretrained")
    p.add_argument("--json", action="store_true", help="print only the JSON")
    p.add_argument("--no-throughput", action="store_true", help="only the tick times and real-time factors")
    p.add_argument("--episodes", type=positive_int, default=64, help="episodes per throughput point. Default: 64")
    p.add_argument("--studies", action="store_true",
                   help="also time, in the same run, the full evaluation suite of frc, frc_i, teleop and bc on the "
                        "model (bipedbc evaluate, 2 workers) and the collection of 100 demonstrations (bipedbc "
                        "collect, 2 workers), each from scratch in a temporary directory (about 2 minutes more)")
    p.add_argument("--out", type=Path, default=None,
                   help="also write the JSON to this file (docs/results/bench.json feeds bipedbc results)")


def _add_reproduce(sub) -> None:
    p = sub.add_parser("reproduce", help="the whole study: collect, train, DAgger, evaluate, report (main job)",
                       description="Collect teleoperated demonstrations with the synthetic operator, train DCM Net "
                                   "and W Net (paper MLPs), run DAgger rounds (BC in the loop, operator as shadow "
                                   "labeller), export, evaluate frc, frc_i, teleop and bc, write OUT/report.md. "
                                   "Default size: under 20 minutes on 2 cores; --full: paper scale. Resumable: rerun "
                                   "the same command after an interruption.")
    p.add_argument("--out", type=Path, default=Path("runs/reproduce"), help="Default: runs/reproduce")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--full", action="store_true",
                      help="paper scale: 400 demonstrations, the full evaluation suite (50 min on 2 cores); "
                           "the shipped model comes from it")
    size.add_argument("--tiny", action="store_true", help="a minutes-long smoke run of every step")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=int, default=0, help="one training seed (one pipeline). Default: 0")
    seeds.add_argument("--seeds", type=seed_list, default=None, metavar="SEEDS",
                       help="several training seeds (0-4, 0,3,7): one pipeline each, every final model and the "
                            "baselines on the same suite and evaluation seeds, the goals judged over all of them "
                            "(OUT/results.json, OUT/report.md)")
    _workers(p)
    _cluster(p)
    _sensing(p)
    p.add_argument("--inputs", choices=("robot", "robot+felt"), default="robot+felt",
                   help="network inputs of the main pipeline: robot+felt (the nine features plus the felt external "
                        "wrench of the robot's momentum observer; docs/bc.md) or robot (the paper's nine features "
                        "only). The paper's design (robot, plain cloning) is always trained and evaluated for "
                        "comparison. Default: robot+felt")
    p.add_argument("--xi-ref-filters", metavar="HZ,...",
                   help="also offer the model selection every round with these cut-offs of a low-pass on DCM Net's "
                        "xi_ref (0 = none; e.g. 15,8,4,0), written to the model's controller.json. More resistance "
                        "on pulses, at the cost of smoothness (docs/bc.md). Default: the size's (none, except "
                        "--tiny's 8,0)")
    p.add_argument("--ensemble", type=_ensemble_count, default=1, metavar="K",
                   help="train every round K times from initialisation seeds 1000 apart and use the mean of the K "
                        "models, in one ONNX graph (K times the training and the tick's cost; docs/bc.md, \"Where "
                        "the spread comes from\"). Default: 1")
    p.add_argument("--w-lead", type=_w_lead, default=None, metavar="MS",
                   help="W Net learns the operator's W_ref this many ms after its window's last sample: the "
                        "operator's reflex delay, which the student need not copy (DCM Net always learns xi_ref at "
                        "the window's end; docs/bc.md, \"Cloning without the operator's reaction time\"). "
                        "0 to 200. Default: the size's")
    p.add_argument("--side-by-side", action="store_true",
                   help="with --seeds on one machine: run the pipelines at once, a process each (logs in "
                        "OUT/seed_K/log.txt, every line echoed with its seed), after the baselines' cases, instead "
                        "of one after another: the same results; faster only with cores to spare (at least "
                        "--workers per seed; on 2 cores it was slower, docs/scaling.md)")
    p.add_argument("--install-pretrained", action="store_true",
                   help="copy the final model into the package (bipedbc/pretrained: model.json of both nets and "
                        "the fused bc.onnx), the model behind --model pretrained; with --robot hardware into "
                        "bipedbc/pretrained_hardware, the model behind --model pretrained-hardware. With --seeds: "
                        "the study's final models are scored alike by the selection rule (tuning pushes, "
                        "evaluation seeds 0-2) and the best is installed (OUT/shipped.json)")
    _robot_options(p, faults=False)
    _push_limits_option(p)
    _coupling_option(p, "the demonstrations, the DAgger rounds and the teleop baseline")
    p.add_argument("--randomise", action="store_true",
                   help="demonstrations and DAgger rounds on robots drawn from the mismatch grid (collect "
                        "--randomise); model selection and evaluation on the nominal robot")


def _add_teleop_report(sub) -> None:
    p = sub.add_parser("teleop-report", help="thresholds of frc, frc_i and teleop vs the reference limit; jerk",
                       description="Largest amplitude survived (1 N grid, no loss of foot contact, no topple) by "
                                   "frc, frc_i and teleop for square pulses of 100, 180, 500 ms and ramp-and-hold "
                                   "forces with 0.5, 1, 2 s rises, next to the reference limit; and the jerk "
                                   "costs on a 100 ms pulse at 80 %% of frc's threshold. Writes OUT/teleop_report.json "
                                   "and .md.")
    p.add_argument("--out", type=Path, default=Path("runs/teleop_report"), help="Default: runs/teleop_report")
    _sensing(p)
    p.add_argument("--seed", type=int, default=0, help="Default: 0")
    _workers(p)


def _add_dataset(sub) -> None:
    p = sub.add_parser("dataset", help="inspect or validate a demonstration dataset")
    dsub = p.add_subparsers(dest="dataset_command", required=True, parser_class=Parser)
    q = dsub.add_parser("info", help="episodes, samples, duration, per-column statistics, splits")
    q.add_argument("file", type=Path)
    q.add_argument("--json", action="store_true", help="print JSON only")
    q = dsub.add_parser("validate", help="check shapes, NaN/inf, sample period, units and splits; exit 1 if bad")
    q.add_argument("file", type=Path)
    q = dsub.add_parser("export", help="write the demonstrations as a LeRobot v3.0 or a robomimic dataset",
                        description="LeRobot v3.0: parquet data and episode files, meta/info.json, meta/stats.json, "
                                    "meta/tasks.parquet (needs pyarrow, not lerobot). robomimic: one HDF5 file, "
                                    "data/demo_N with obs/, actions and the mask/ splits.")
    q.add_argument("file", type=Path)
    q.add_argument("--format", choices=("lerobot", "robomimic"), required=True)
    q.add_argument("--out", type=Path, required=True, help="directory (lerobot) or .hdf5 file (robomimic)")
    q.add_argument("--operator", choices=("human", "synthetic", "all"), default="all",
                   help="whose episodes (aborted ones never). Default: all")


def _add_console(sub) -> None:
    p = sub.add_parser("console", help="the live operator console: a person balances the robot in the browser",
                       description="Starts a local web server and prints its URL on a line of its own; the page is "
                                   "the operator's console (docs/console.md). The simulation runs in the server at "
                                   "wall-clock pace; each finished episode is written to OUT/demonstrations.h5 at "
                                   "once. --view plays a recorded episode or a simulate output instead.")
    p.add_argument("--out", type=Path, default=None, help="session directory (its demonstrations.h5 resumes)")
    p.add_argument("--device", default="keyboard",
                   help="keyboard (or mouse), gamepad, board (a Wii Balance Board through evdev), or a recorded "
                        "device stream (*.jsonl, *.evdev). Default: keyboard")
    p.add_argument("--pushes", nargs="+", default=["paper"],
                   help="paper, mixed (push sets, drawn per episode) or push specs (every episode). Default: paper")
    p.add_argument("--operator-name", default="anonymous", help="recorded with every episode. Default: anonymous")
    p.add_argument("--port", type=int, default=8765, help="0: any free port. Default: 8765")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on; any but the loopback requires the token in the printed URL. "
                        "Default: 127.0.0.1")
    p.add_argument("--no-browser", action="store_true", help="print the URL, do not open a browser")
    p.add_argument("--seed", type=int, default=0, help="episode seeds (pushes, sensor noise). Default: 0")
    p.add_argument("--sensing", choices=("ideal", "realistic"), default="realistic", help="Default: realistic")
    _coupling_option(p, "the person's teleoperated loop, recorded in the dataset header (a session resumed with "
                        "another is refused)")
    p.add_argument("--time-scale", type=float, default=None,
                   help="run simulated time this many times slower than real time (1-8). Default: 1, raised "
                        "(and recorded) if the machine cannot keep up")
    p.add_argument("--board", default=None, help="the board's /dev/input/eventN (default: found by its name)")
    p.add_argument("--settle", type=float, default=2.0,
                   help="seconds each episode goes on after its last push (the recovery). Default: 2")
    p.add_argument("--view", type=Path, default=None,
                   help="play a recording instead: a simulate --out directory, a dataset, or a session directory")
    p.add_argument("--episode", type=int, default=None, help="with --view on a dataset: which episode (default last)")
    p.add_argument("--bench", action="store_true",
                   help="measure real-time pacing instead: one episode of --pushes with a scripted device and a "
                        "WebSocket client taking every frame; prints JSON (tick work, lateness, ticks late, frames/s)")
    p.add_argument("--bench-out", type=Path, default=None, help="with --bench: also write the JSON to this file")


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="train DCM Net and/or W Net on a demonstration dataset",
                       description="Supervised training on 9 x 100 windows of estimated robot features; targets "
                                   "xi_ref (DCM Net) and W_ref (W Net). Defaults: the paper's simulator models for "
                                   "mlp, its robot models for cnn_mlp. A checkpoint per epoch; --resume continues.")
    p.add_argument("--data", type=Path, required=True, help="dataset file from bipedbc collect")
    p.add_argument("--net", choices=("dcm", "w", "both"), required=True, help="which network(s); both: OUT/dcm, OUT/w")
    p.add_argument("--arch", choices=("mlp", "cnn_mlp", "lstm_mlp"), default="mlp", help="Default: mlp")
    p.add_argument("--config", default=None,
                   help="JSON file or inline JSON {'arch': {...}, 'train': {...}} overriding the defaults")
    p.add_argument("--epochs", type=int, default=None, help="epochs (overrides the config)")
    p.add_argument("--seed", type=int, default=None, help="training seed (overrides the config)")
    p.add_argument("--out", type=Path, required=True, help="model directory")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in OUT")
    p.add_argument("--threads", type=int, default=2, help="PyTorch threads. Default: 2")
    p.add_argument("--inputs", choices=("robot", "robot+felt"), default=None,
                   help="network inputs: robot (nine features) or robot+felt (plus the felt external wrench; "
                        "docs/bc.md). Default: the config's (robot)")
    p.add_argument("--operator", choices=("human", "synthetic", "all"), default=None,
                   help="learn from human (bipedbc console), synthetic or all episodes; aborted ones never. "
                        "Default: the config's (all)")
    p.add_argument("--w-lead", type=_w_lead, default=None, metavar="MS",
                   help="W Net learns W_ref this many ms after its window's last sample (TrainConfig.target_lead_s; "
                        "docs/bc.md, \"Cloning without the operator's reaction time\"). Default: the config's (0)")


def _add_distill(sub) -> None:
    p = sub.add_parser("distill", help="train a smaller, faster student of a bc model on the model's own answers",
                       description="Relabels a demonstration dataset with the teacher's predictions (OUT/"
                                   "teacher_labels.h5), trains both student nets on them (default: 25 means of 4 rows "
                                   "and the newest row of the window, layers of at most 128; --config overrides), "
                                   "exports OUT/bc.onnx and "
                                   "prints both graphs' inference times. Best on a dataset the teacher drove: "
                                   "bipedbc collect --dagger-model TEACHER --beta 0.")
    p.add_argument("--teacher", required=True,
                   help="model directory of the teacher (or pretrained)")
    p.add_argument("--data", type=Path, required=True, help="dataset file from bipedbc collect")
    p.add_argument("--out", type=Path, required=True, help="model directory of the student")
    p.add_argument("--config", default=None,
                   help="JSON file or inline JSON {'arch': {...}, 'train': {...}} overriding the student's defaults")
    p.add_argument("--epochs", type=positive_int, default=None, help="epochs (overrides the config)")
    p.add_argument("--seed", type=int, default=None, help="training seed (overrides the config)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in OUT")
    p.add_argument("--threads", type=positive_int, default=2, help="PyTorch threads. Default: 2")


def _add_tune(sub) -> None:
    p = sub.add_parser("tune", help="Bayesian hyperparameter search (Optuna TPE, two objectives)",
                       description="Search table 1's space for one net and structure; objectives: validation "
                                   "RMSE (normalised) and single-sample inference time (one thread). Pruning of "
                                   "hopeless trials; the Pareto set and the picked model at the end "
                                   "(OUT/pareto.json, OUT/best_config.json for bipedbc train --config). Several "
                                   "workers may run the same command on one --storage; a rerun resumes.")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--net", choices=("dcm", "w"), required=True)
    p.add_argument("--arch", choices=("mlp", "cnn_mlp", "lstm_mlp"), required=True)
    p.add_argument("--trials", type=int, default=12, help="trials in the study (budget default: 12, ~10 min)")
    p.add_argument("--storage", default=None, help="Optuna storage URL. Default: sqlite:///OUT/tune.db")
    p.add_argument("--study", default=None, help="study name. Default: <net>_<arch>")
    p.add_argument("--epochs", type=int, default=3, help="epochs per trial. Default: 3")
    p.add_argument("--windows", type=int, default=40000, help="training windows per epoch. Default: 40000")
    p.add_argument("--inputs", choices=("robot", "robot+felt"), default="robot",
                   help="network inputs (see bipedbc train --inputs). Default: robot")
    p.add_argument("--seed", type=int, default=0, help="Default: 0")
    p.add_argument("--out", type=Path, default=None, help="Default: runs/tune/<net>_<arch>")
    p.add_argument("--threads", type=int, default=1, help="PyTorch threads per worker. Default: 1")


def _add_nets_report(sub) -> None:
    p = sub.add_parser("nets-report", help="compare trained nets: test RMSE per axis and inference time",
                       description="For each model directory: RMSE per axis on the test episodes (physical units "
                                   "and normalised by the target's std) and single-sample inference time "
                                   "(median, p99; one thread; PyTorch and ONNX Runtime). Writes "
                                   "OUT/nets_report.md, .json and predictions.png (figure 9).")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--models", type=Path, nargs="+", required=True, help="model directories (or parents of dcm/, w/)")
    p.add_argument("--out", type=Path, default=Path("runs/nets_report"), help="Default: runs/nets_report")


def _add_export(sub) -> None:
    p = sub.add_parser("export", help="export trained nets to ONNX (DIR/model.onnx) and check parity",
                       description="Writes model.onnx (raw 100 x 9 feature window in, physical target out; the "
                                   "normaliser is inside the graph) for each model directory and checks it "
                                   "against PyTorch on random windows of the training range.")
    p.add_argument("models", type=Path, nargs="+",
                   help="model directories (a directory holding dcm/ and w/ also works)")
    p.add_argument("--precision", choices=("float32", "float64"), default="float32",
                   help="graph precision: float32 (fast, for the robot) or float64 (exact). Default: float32")


def _add_build_model(sub) -> None:
    p = sub.add_parser("build-model", help="regenerate (or --check) the MJCF files from core/params.py")
    p.add_argument("--check", action="store_true", help="exit 1 if the committed XML differs from core/params.py")


def _add_tune_frc(sub) -> None:
    p = sub.add_parser("tune-frc", help="tune the FRC / FRC-I gains (reproduces the gains in core/params.py)",
                       description="Bayesian (TPE) search of the FRC gains: maximise the mean fraction of "
                                   "the reference limit survived on a tuning push set (not the evaluation "
                                   "set) under realistic sensing, subject to a calmness bound on joint-torque "
                                   "jitter while standing. Resumable (Optuna storage).")
    p.add_argument("--controller", choices=("frc", "frc_i"), default="frc", help="which controller to tune")
    p.add_argument("--trials", type=int, default=120,
                   help="total trials in the study (a rerun resumes up to this). Default: 120")
    p.add_argument("--storage", default=None,
                   help="Optuna storage URL. Default: sqlite:///OUT/<controller>.db (a local file)")
    p.add_argument("--study", default=None, help="study name. Default: tune_<controller>")
    p.add_argument("--seed", type=int, default=0, help="sampler and sensor seed. Default: 0")
    p.add_argument("--workers", type=positive_int, default=2, help="processes evaluating the tuning pushes. Default: 2")
    _cluster(p)
    p.add_argument("--out", type=Path, default=Path("runs/tune_frc"),
                   help="output directory. Default: runs/tune_frc")


def _add_results(sub) -> None:
    p = sub.add_parser("results", help="the results table (docs/results.md, the README's) from results.json",
                       description="Writes the thresholds, goals and smoothness of an evaluation's results.json as "
                                   "Markdown (with the run's date, commit, seeds and command) and replaces the table "
                                   "between the README's results markers. Never edit those tables by hand.")
    p.add_argument("results", type=Path, help="results.json of bipedbc evaluate")
    p.add_argument("--out", type=Path, default=Path("docs/results.md"), help="Default: docs/results.md")
    p.add_argument("--readme", type=Path, default=Path("README.md"),
                   help="README whose results block is replaced. Default: README.md")
    p.add_argument("--no-readme", action="store_true", help="write only --out")


def _add_robustness_report(sub) -> None:
    p = sub.add_parser("robustness-report", help="the robustness tables and heat map from robustness.json",
                       description="Writes the tables and the heat map of a robustness.json (bipedbc evaluate "
                                   "--robustness) as Markdown and PNG, with the run's command and seeds. Never edit "
                                   "those tables by hand.")
    p.add_argument("results", type=Path, nargs="+",
                   help="robustness.json of bipedbc evaluate --robustness; several (one per training seed's model, "
                        "the same grid and evaluation seeds): the goals judged over all of them")
    p.add_argument("--out", type=Path, default=Path("docs/robustness_results.md"),
                   help="Default: docs/robustness_results.md (and its .png)")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="bipedbc", description="Standing balance of a Little-HERMES-class biped in MuJoCo: "
                    "conventional (FRC) and learned balance controllers, pushes, evaluation.")
    parser.add_argument("--version", action="version", version=f"bipedbc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    _add_simulate(sub)
    _add_view(sub)
    _add_limit(sub)
    _add_threshold(sub)
    _add_demo(sub)
    _add_collect(sub)
    _add_evaluate(sub)
    _add_bench(sub)
    _add_reproduce(sub)
    _add_teleop_report(sub)
    _add_dataset(sub)
    _add_train(sub)
    _add_distill(sub)
    _add_tune(sub)
    _add_nets_report(sub)
    _add_export(sub)
    _add_build_model(sub)
    _add_tune_frc(sub)
    _add_results(sub)
    _add_robustness_report(sub)
    _add_console(sub)
    return parser
