"""The ``bipedbc`` command line. Every command's options carry their units in ``--help``."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from bipedbc.control.registry import CONTROLLERS
from bipedbc.errors import BipedbcError, CliError
from bipedbc.params import OPERATOR_NOISE
from bipedbc.sim.pushes import PushSpecError, parse_push
from bipedbc.sim.sensing import SENSING_CONDITIONS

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


def positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not x > 0 or x != x or x == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return x


def _episode_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default="frc", choices=CONTROLLERS,
                   help="balance controller: frc (PD to the fixed upright reference), frc_i (with integral "
                        "action on CoM x), teleop (an operator through the Balance Feedback Interface, "
                        "equation 4) or bc (the behaviour-cloned controller; needs --model). Default: frc")
    p.add_argument("--push", action="append", type=push_arg, default=[], metavar="SPEC", help=PUSH_HELP)
    p.add_argument("--duration", type=positive_float, default=4.0, help="episode length (s). Default: 4")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and biases. Default: 0")
    p.add_argument("--sensing", choices=SENSING_CONDITIONS, default="realistic",
                   help="sensor condition: realistic (noise, bias, quantisation, 1-tick latency) or ideal. "
                        "Default: realistic")
    p.add_argument("--model", type=Path, default=None,
                   help="model directory of --controller bc: holds dcm/ and w/ (bipedbc train --net both)")
    p.add_argument("--operator", default="human", metavar="human|FILE",
                   help="operator of --controller teleop: 'human' (the synthetic human, seeded by --seed) or "
                        "a recorded operator to replay (CSV/HDF5, schema in docs/teleop.md). Default: human")
    p.add_argument("--video", type=Path, default=None, metavar="FILE.mp4",
                   help="also render the episode offscreen to this MP4 (needs MUJOCO_GL=egl or osmesa)")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="bipedbc", description="Standing balance of a Little-HERMES-class biped in MuJoCo: "
                    "conventional (FRC) and learned balance controllers, pushes, evaluation.")
    from bipedbc import __version__

    parser.add_argument("--version", action="version", version=f"bipedbc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    p = sub.add_parser("simulate", help="run one episode and write summary, time series and figure",
                       description="Run one episode at the 1.8 ms control period and write DIR/summary.json, "
                                   "DIR/timeseries.csv (columns in docs/timeseries.md) and DIR/episode.png.")
    _episode_options(p)
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument("--no-figure", action="store_true", help="skip the PNG figure")
    p.add_argument("--full", action="store_true",
                   help="simulate the whole duration even after balance is lost (default: stop 0.5 s after)")

    p = sub.add_parser("view", help="open MuJoCo's interactive viewer on an episode (needs a display)",
                       description="Simulate an episode, then replay it in MuJoCo's passive viewer in real time.")
    _episode_options(p)

    p = sub.add_parser("limit", help="reference limit of a push for a robot with both point feet planted",
                       description="Largest amplitude (N) of the push's shape that the idealised robot "
                                   "(inverted pendulum, CoP anywhere between the feet, no stepping) survives, "
                                   "and the static bounds without and with lean. Assumptions in the output.")
    p.add_argument("--push", action="append", type=push_arg, required=True, metavar="SPEC", help=PUSH_HELP)
    p.add_argument("--json", action="store_true", help="print JSON only")

    p = sub.add_parser("threshold", help="first amplitudes (1 N grid) with foot slip and with loss of foot contact",
                       description="For each push shape, raise the amplitude on a 1 N grid (bracketing and "
                                   "bisection, same answer as the paper's linear scan) until a foot loses contact; "
                                   "report that amplitude, the first with foot slip, and both as fractions of the "
                                   "push's reference limit. The spec's own amplitude is ignored.")
    p.add_argument("--controller", default="frc", choices=CONTROLLERS, help="Default: frc")
    p.add_argument("--push", action="append", type=push_arg, required=True, metavar="SPEC", help=PUSH_HELP)
    p.add_argument("--sensing", choices=SENSING_CONDITIONS, default="realistic", help="Default: realistic")
    p.add_argument("--seed", type=int, default=0, help="sensor seed. Default: 0")
    p.add_argument("--model", type=Path, default=None, help="model directory of a learned controller")
    p.add_argument("--json", action="store_true", help="print JSON only")

    p = sub.add_parser("demo", help="the main job for now: push-recovery demo with frc and frc_i",
                       description="Runs frc and frc_i against a moderate square push, a ramp-and-hold force "
                                   "and a huge push, writes every episode's files under OUT and prints a "
                                   "table with each push's reference limit.")
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory. Default: runs/demo")
    p.add_argument("--sensing", choices=SENSING_CONDITIONS, default="realistic", help="Default: realistic")
    p.add_argument("--seed", type=int, default=0, help="Default: 0")

    p = sub.add_parser("collect", help="collect teleoperated demonstrations into an HDF5 dataset",
                       description="Episodes of random pushes (random amplitude and direction, each after the "
                                   "robot recovered from the last) balanced by the synthetic operator through "
                                   "the BFI; acquisition halts at balance loss and only the part before the "
                                   "losing push is kept. Written episode by episode (an interrupted file is "
                                   "valid); --resume continues it. Layout in docs/dataset.md.")
    p.add_argument("--episodes", type=int, required=True, help="number of episodes in the finished file")
    p.add_argument("--out", type=Path, required=True, help="dataset file (.h5); refused if it exists without --resume")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (pushes, operator variation, noise). Default: 0")
    p.add_argument("--workers", type=int, default=2, help="processes. Default: 2")
    p.add_argument("--pushes", choices=("paper", "mixed"), default="mixed",
                   help="paper: 180 ms square waves at the CoM; mixed: squares 50-600 ms, series, ramp-and-hold, "
                        "irregular pushes at random trunk points. Default: mixed")
    p.add_argument("--sensing", choices=SENSING_CONDITIONS, default="realistic", help="Default: realistic")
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

    p = sub.add_parser("evaluate", help="the evaluation suite (pulses, jerk, ramps, FRC front, impulses) -> report",
                       description="Section 3 of the paper and beyond, for the given controllers: square-pulse "
                                   "thresholds (figure 13), jerk costs (table 4), ramp-and-hold forces, the FRC "
                                   "family's resistance-smoothness front, impulse thresholds against irregular "
                                   "pushes (figures 14-15). Writes OUT/results.json (schema in docs/evaluation.md), "
                                   "OUT/report.md and PNG figures. Finished episodes are cached in OUT/episodes: "
                                   "rerun the same command to resume.")
    p.add_argument("--controllers", default="frc,frc_i,bc,teleop",
                   help="comma-separated, from " + ", ".join(CONTROLLERS) + ". Default: frc,frc_i,bc,teleop")
    p.add_argument("--model", default=None, help="bc model directory, or 'pretrained' (shipped with the package)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--sensing", choices=SENSING_CONDITIONS, default="realistic", help="Default: realistic")
    p.add_argument("--seed", type=int, default=0, help="seed of sensors, operator and irregular pushes. Default: 0")
    p.add_argument("--workers", type=int, default=2, help="processes. Default: 2")
    p.add_argument("--quick", action="store_true", help="reduced suite (fewer widths and cases, same code paths)")
    p.add_argument("--batch", type=int, default=8,
                   help="bc episodes advanced together per worker (one network call per tick for all); 1: one "
                        "at a time. Default: 8")
    p.add_argument("--parts", default="pulses,jerk,ramps,front,impulse",
                   help="comma-separated subset of pulses,jerk,ramps,front,impulse. Default: all")

    p = sub.add_parser("bench", help="controller tick times, real-time factors and evaluation throughput",
                       description="A benchmark, not a test: FRC and BC tick times (median, p99) in the closed loop "
                                   "over a 4 s episode with pushes on one thread, the real-time factor of one "
                                   "episode each, and evaluation episodes per second for batch sizes 1, 8, 64 and "
                                   "1 and 2 workers. Prints a table and the JSON (--json: the JSON only).")
    p.add_argument("--model", default="pretrained", help="bc model directory or 'pretrained'. Default: pretrained")
    p.add_argument("--json", action="store_true", help="print only the JSON")
    p.add_argument("--no-throughput", action="store_true", help="only the tick times and real-time factors")
    p.add_argument("--episodes", type=int, default=64, help="episodes per throughput point. Default: 64")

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
    p.add_argument("--seed", type=int, default=0, help="Default: 0")
    p.add_argument("--workers", type=int, default=2, help="processes. Default: 2")
    p.add_argument("--sensing", choices=SENSING_CONDITIONS, default="realistic", help="Default: realistic")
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
    p.add_argument("--install-pretrained", action="store_true",
                   help="copy the final model into the package (bipedbc/pretrained: model.json of both nets and "
                        "the fused bc.onnx), the model behind --model pretrained")

    p = sub.add_parser("teleop-report", help="thresholds of frc, frc_i and teleop vs the reference limit; jerk",
                       description="Largest amplitude survived (1 N grid, no loss of foot contact, no topple) by "
                                   "frc, frc_i and teleop for square pulses of 100, 180, 500 ms and ramp-and-hold "
                                   "forces with 0.5, 1, 2 s rises, next to the reference limit; and the jerk "
                                   "costs on a 100 ms pulse at 80 %% of frc's threshold. Writes OUT/teleop_report.json "
                                   "and .md.")
    p.add_argument("--out", type=Path, default=Path("runs/teleop_report"), help="Default: runs/teleop_report")
    p.add_argument("--sensing", choices=SENSING_CONDITIONS, default="realistic", help="Default: realistic")
    p.add_argument("--seed", type=int, default=0, help="Default: 0")
    p.add_argument("--workers", type=int, default=2, help="processes. Default: 2")

    p = sub.add_parser("dataset", help="inspect or validate a demonstration dataset")
    dsub = p.add_subparsers(dest="dataset_command", required=True, parser_class=Parser)
    q = dsub.add_parser("info", help="episodes, samples, duration, per-column statistics, splits")
    q.add_argument("file", type=Path)
    q.add_argument("--json", action="store_true", help="print JSON only")
    q = dsub.add_parser("validate", help="check shapes, NaN/inf, sample period, units and splits; exit 1 if bad")
    q.add_argument("file", type=Path)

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

    p = sub.add_parser("nets-report", help="compare trained nets: test RMSE per axis and inference time",
                       description="For each model directory: RMSE per axis on the test episodes (physical units "
                                   "and normalised by the target's std) and single-sample inference time "
                                   "(median, p99; one thread; PyTorch and ONNX Runtime). Writes "
                                   "OUT/nets_report.md, .json and predictions.png (figure 9).")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--models", type=Path, nargs="+", required=True, help="model directories (or parents of dcm/, w/)")
    p.add_argument("--out", type=Path, default=Path("runs/nets_report"), help="Default: runs/nets_report")

    p = sub.add_parser("export", help="export trained nets to ONNX (DIR/model.onnx) and check parity",
                       description="Writes model.onnx (raw 100 x 9 feature window in, physical target out; the "
                                   "normaliser is inside the graph) for each model directory and checks it "
                                   "against PyTorch on random windows of the training range.")
    p.add_argument("models", type=Path, nargs="+",
                   help="model directories (a directory holding dcm/ and w/ also works)")
    p.add_argument("--precision", choices=("float32", "float64"), default="float32",
                   help="graph precision: float32 (fast, for the robot) or float64 (exact). Default: float32")

    p = sub.add_parser("build-model", help="regenerate (or --check) the MJCF files from params.py")
    p.add_argument("--check", action="store_true", help="exit 1 if the committed XML differs from params.py")

    p = sub.add_parser("tune-frc", help="tune the FRC / FRC-I gains (reproduces the gains in params.py)",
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
    p.add_argument("--workers", type=int, default=2, help="processes evaluating the tuning pushes. Default: 2")
    p.add_argument("--out", type=Path, default=Path("runs/tune_frc"),
                   help="output directory. Default: runs/tune_frc")
    return parser


def cmd_simulate(args) -> int:
    from bipedbc.evaluation.episode import run_episode

    ep = run_episode(args.controller, args.push, args.duration, args.seed, args.sensing, record=True,
                     stop_after_loss=None if args.full else 0.5, model_dir=args.model, operator=args.operator)
    ep.write(args.out, figure=not args.no_figure)
    s = ep.summary
    verdict = (f"balance LOST: {s['loss_reason']} at {s['loss_time']:.3f} s" if s["balance_lost"]
               else "balance kept")
    slip = f", foot slip at {s['slip_time']:.3f} s" if s["foot_slip"] else ""
    print(f"{s['controller']}: {verdict}{slip}; max trunk angle {s['max_trunk_angle_deg']:.2f} deg")
    print(f"wrote {args.out}/summary.json, timeseries.csv" + ("" if args.no_figure else ", episode.png"))
    if args.video:
        from bipedbc.viz.render import render_video

        render_video(ep, args.video)
        print(f"wrote {args.video}")
    return 0


def cmd_view(args) -> int:
    from bipedbc.evaluation.episode import run_episode
    from bipedbc.viz.render import render_video, view_episode

    ep = run_episode(args.controller, args.push, args.duration, args.seed, args.sensing, record=True,
                     stop_after_loss=0.5, model_dir=args.model, operator=args.operator)
    if args.video:
        render_video(ep, args.video)
        print(f"wrote {args.video}")
        return 0
    view_episode(ep)
    return 0


def cmd_limit(args) -> int:
    from bipedbc.evaluation.limit import reference_limit

    results = [reference_limit(p) for p in args.push]
    if args.json:
        print(json.dumps(results if len(results) > 1 else results[0], indent=2))
        return 0
    for r in results:
        print(f"{r['push']}")
        print(f"  reference limit: {r['reference_limit_N']:.2f} N (impulse {r['reference_limit_impulse_Ns']:.3f} N*s)")
        print(f"  static bound without lean: {r['static_no_lean_N']:.2f} N; with lean "
              f"{r['lean_m'] * 1000:.0f} mm: {r['static_lean_N']:.2f} N")
    print("assumptions: " + "; ".join(results[0]["assumptions"]))
    return 0


def cmd_threshold(args) -> int:
    from bipedbc.evaluation.limit import reference_limit
    from bipedbc.evaluation.threshold import contact_and_slip_thresholds
    from bipedbc.sim.pushes import format_push

    results = []
    for push in args.push:
        limit = reference_limit(push)["reference_limit_N"]
        r = contact_and_slip_thresholds(args.controller, push, args.sensing, args.seed,
                                        start=max(2, int(0.75 * limit)), model_dir=args.model)
        frac = {k.replace("_N", "_fraction_of_limit"): (v / limit if v is not None else None)
                for k, v in r.items() if k.endswith("_N")}
        results.append({"controller": args.controller, "push_shape": format_push(push.scaled(1.0)),
                        "sensing": args.sensing, "seed": args.seed, "reference_limit_N": limit, **r, **frac})
        if not args.json:
            x = results[-1]

            def show(v, f):
                return "none" if v is None else f"{v} N ({f:.0%} of limit)"

            print(f"{args.controller} {x['push_shape']} ({args.sensing}): contact loss at "
                  f"{show(x['contact_loss_N'], x['contact_loss_fraction_of_limit'])}, foot slip at "
                  f"{show(x['foot_slip_N'], x['foot_slip_fraction_of_limit'])}; limit {limit:.1f} N",
                  flush=True)
    if args.json:
        print(json.dumps(results if len(results) > 1 else results[0], indent=2))
    return 0


def cmd_collect(args) -> int:
    from bipedbc.data.collect import collect

    if args.episodes < 1:
        raise CliError("--episodes must be at least 1", code=2)
    if not 0.0 <= args.beta <= 1.0:
        raise CliError("--beta must lie in [0, 1]", code=2)
    if args.dagger_model is not None:
        from bipedbc.control.bc import BCController

        BCController(args.dagger_model)  # a missing or mismatched model fails here, before any episode runs
    stats = collect(args.out, args.episodes, args.seed, args.pushes, args.sensing, args.workers, args.resume,
                    dagger_model=args.dagger_model, beta=args.beta, operator_noise=args.operator_noise)
    if stats["interrupted"]:
        print(f"interrupted: {args.out} holds {stats['episodes']} finished episodes; "
              "rerun the same command with --resume to continue", file=sys.stderr)
        return 130
    print(f"wrote {args.out}: {stats['episodes']} episodes ({stats['samples']} new samples, "
          f"{stats['losses']} new episodes ended in a loss)")
    return 0


def cmd_teleop_report(args) -> int:
    from bipedbc.evaluation.teleop_report import run_report

    run_report(args.out, args.sensing, args.seed, args.workers)
    return 0


def cmd_dataset(args) -> int:
    from bipedbc.data.dataset import info, validate

    if args.dataset_command == "info":
        d = info(args.file)
        if args.json:
            print(json.dumps(d, indent=2))
            return 0
        print(f"{d['file']}: {d['episodes']} episodes, {d['samples']} samples, {d['duration_s']:.1f} s at "
              f"{d['sample_period_s'] * 1000:.1f} ms; pushes {d['pushes']}, seed {d['seed']}; "
              f"{d['episodes_ending_in_loss']} episodes ended in a loss (truncated)")
        print("splits: " + ", ".join(f"{k} {v}" for k, v in d["splits"].items()))
        for key, st in d["columns"].items():
            mean = ", ".join(f"{v:.4g}" for v in st["mean"])
            std = ", ".join(f"{v:.4g}" for v in st["std"])
            print(f"  {key:<15} mean [{mean}]  std [{std}]")
        return 0
    problems = validate(args.file)
    if problems:
        raise CliError(f"{args.file}: {len(problems)} problem(s): " + "; ".join(problems[:5]))
    print(f"{args.file}: valid")
    return 0


def _model_dirs(paths) -> list[Path]:
    out = []
    for p in paths:
        if (p / "model.json").exists():
            out.append(p)
        else:
            subs = [p / n for n in ("dcm", "w") if (p / n / "model.json").exists()]
            if not subs:
                raise CliError(f"{p}: no saved model here (model.json) nor in {p}/dcm, {p}/w")
            out.extend(subs)
    return out


def cmd_train(args) -> int:
    import torch

    from bipedbc.learning.config import ArchConfig, TrainConfig, default_for, load_config_arg, to_dict
    from bipedbc.learning.train import train

    torch.set_num_threads(max(1, args.threads))
    override = load_config_arg(args.config)
    nets = ("dcm", "w") if args.net == "both" else (args.net,)
    for net in nets:
        arch, cfg = default_for(net, args.arch)
        arch = ArchConfig.from_dict({**to_dict(arch), **override.get("arch", {}),
                                     **({"inputs": args.inputs} if args.inputs else {})})
        t = {**to_dict(cfg), **override.get("train", {})}
        if args.epochs is not None:
            t["epochs"] = args.epochs
        if args.seed is not None:
            t["seed"] = args.seed
        cfg = TrainConfig.from_dict(t)
        out = args.out / net if args.net == "both" else args.out
        r = train(args.data, net, arch, cfg, out, resume=args.resume)
        print(f"{net}: best epoch {r['best_epoch']} of {r['epochs']}, validation loss {r['val_loss']:.4g}; "
              f"saved in {out}")
    return 0


def cmd_tune(args) -> int:
    import torch

    from bipedbc.learning.tune import run_tune

    torch.set_num_threads(max(1, args.threads))
    out = args.out or Path("runs/tune") / f"{args.net}_{args.arch}"
    run_tune(args.data, args.net, args.arch, args.trials, args.storage, args.study, out, args.epochs, args.seed,
             args.windows, inputs=args.inputs)
    return 0


def cmd_nets_report(args) -> int:
    from bipedbc.learning.nets_report import run_nets_report

    run_nets_report(args.data, _model_dirs(args.models), args.out)
    return 0


def cmd_export(args) -> int:
    from bipedbc.learning.onnx_check import export_and_check

    for d in _model_dirs(args.models):
        r = export_and_check(d, precision=args.precision)
        print(f"{d}: wrote {r['onnx']} ({r['precision']}), max |ONNX - PyTorch| = {r['max_abs_diff']:.2e} "
              f"on normalised outputs ({r['max_abs_diff_physical']:.2e} in physical units), {r['windows']} windows")
    for p in args.models:
        if args.precision == "float32" and all((p / n / "model.json").exists() for n in ("dcm", "w")):
            from bipedbc.learning.onnx_check import export_fused_and_check

            r = export_fused_and_check(p)
            print(f"{p}: wrote {r['onnx']} (both nets in one graph), max |ONNX - PyTorch| = {r['max_abs_diff']:.2e} "
                  f"on normalised outputs, {r['windows']} windows")
    return 0


def cmd_build_model(args) -> int:
    from bipedbc.robot.mjcf import MODEL_DIR, expected_model_files, write_model_files

    if args.check:
        stale = [n for n, text in expected_model_files().items()
                 if not (MODEL_DIR / n).exists() or (MODEL_DIR / n).read_text() != text]
        if stale:
            raise CliError(f"MJCF out of date with params.py: {', '.join(stale)} (run: bipedbc build-model)")
        print("MJCF files match params.py")
        return 0
    for path in write_model_files():
        print(f"wrote {path}")
    return 0


def cmd_evaluate(args) -> int:
    from bipedbc.evaluation.suite import SuiteConfig, evaluate, resolve_model

    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise CliError(f"--controllers: unknown {', '.join(bad) or '(empty)'}; choose from {', '.join(CONTROLLERS)}", 2)
    parts = tuple(p.strip() for p in args.parts.split(",") if p.strip())
    known = ("pulses", "jerk", "ramps", "front", "impulse")
    if not parts or any(p not in known for p in parts):
        raise CliError(f"--parts: choose from {', '.join(known)}", 2)
    if "bc" in controllers and args.model is None:
        raise CliError("--controllers includes bc: give --model DIR (or --model pretrained)", 2)
    if args.workers < 1:
        raise CliError("--workers must be at least 1", 2)
    kw = {"controllers": controllers, "model": resolve_model(args.model), "sensing": args.sensing,
          "seed": args.seed, "parts": parts}
    cfg = SuiteConfig.quick(**kw) if args.quick else SuiteConfig(**kw)
    command = "bipedbc " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith("bipedbc") else \
        f"bipedbc evaluate --controllers {args.controllers} --model {args.model} --out {args.out}"
    if args.batch < 1:
        raise CliError("--batch must be at least 1", 2)
    try:
        res = evaluate(cfg, args.out, args.workers, command, batch=args.batch)
    except KeyboardInterrupt:
        print(f"bipedbc evaluate: interrupted; finished episodes are kept in {args.out / 'episodes'}: rerun the same "
              "command to resume", file=sys.stderr)
        return 130
    for g in res["goals"]:
        print(f"[{'met' if g['met'] else ('MISSED' if g['met'] is False else 'n/a')}] {g['goal']}: {g['detail']}")
    print(f"wrote {args.out / 'results.json'} and {args.out / 'report.md'} ({res['timings']['total_s']:.0f} s)")
    return 0


def cmd_bench(args) -> int:
    from bipedbc.evaluation.bench import format_table, run_bench
    from bipedbc.evaluation.suite import resolve_model

    model = resolve_model(args.model)
    from bipedbc.control.bc import BCController

    BCController(model)
    r = run_bench(model, episodes=max(2, args.episodes), throughput_runs=not args.no_throughput)
    if not args.json:
        print(format_table(r))
    print(json.dumps(r, indent=2))
    return 0


def cmd_reproduce(args) -> int:
    from bipedbc.reproduce import install_pretrained, reproduce

    if args.workers < 1:
        raise CliError("--workers must be at least 1", 2)
    size = "full" if args.full else ("tiny" if args.tiny else "default")
    filters = None
    if args.xi_ref_filters is not None:
        try:
            filters = tuple(float(f) for f in args.xi_ref_filters.split(","))
        except ValueError:
            raise CliError(f"--xi-ref-filters: comma-separated cut-offs in Hz, not {args.xi_ref_filters!r}",
                           2) from None
        if not all(0 <= f < float("inf") for f in filters):
            raise CliError(f"--xi-ref-filters: cut-offs must be >= 0 Hz, not {args.xi_ref_filters!r}", 2)
    try:
        r = reproduce(args.out, size, args.seed, args.workers, args.sensing, inputs=args.inputs,
                      xi_ref_filters=filters)
    except KeyboardInterrupt:
        print(f"bipedbc reproduce: interrupted; what finished is kept in {args.out}: rerun the same command to "
              "resume", file=sys.stderr)
        return 130
    for g in r["goals"]:
        print(f"[{'met' if g['met'] else ('MISSED' if g['met'] is False else 'n/a')}] {g['goal']}")
    if args.install_pretrained:
        print(f"installed the final model as {install_pretrained(Path(r['final_model']))}")
    return 0


def cmd_demo(args) -> int:
    from bipedbc.evaluation.demo import run_demo

    run_demo(args.out, args.sensing, args.seed)
    return 0


def cmd_tune_frc(args) -> int:
    from bipedbc.evaluation.tune_frc import run_tuning

    run_tuning(args)
    return 0


COMMANDS = {
    "simulate": cmd_simulate,
    "view": cmd_view,
    "limit": cmd_limit,
    "threshold": cmd_threshold,
    "build-model": cmd_build_model,
    "train": cmd_train,
    "export": cmd_export,
    "tune": cmd_tune,
    "nets-report": cmd_nets_report,
    "collect": cmd_collect,
    "dataset": cmd_dataset,
    "teleop-report": cmd_teleop_report,
    "demo": cmd_demo,
    "tune-frc": cmd_tune_frc,
    "evaluate": cmd_evaluate,
    "bench": cmd_bench,
    "reproduce": cmd_reproduce,
}


def main(argv: list[str] | None = None) -> int:
    """Run one command; user-facing failures are one line on stderr and a non-zero exit
    (set BIPEDBC_DEBUG=1 for the traceback)."""
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print(f"bipedbc {args.command}: interrupted", file=sys.stderr)
        return 130
    except (BipedbcError, OSError, ValueError, RuntimeError) as e:
        if os.environ.get("BIPEDBC_DEBUG"):
            raise
        code = e.code if isinstance(e, CliError) else 1
        message = " ".join(str(e).split()) or type(e).__name__
        print(f"bipedbc {args.command}: error: {message}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
