"""The ``bipedbc`` commands: each turns parsed options into one library call and prints its result.

The commands that train (train, tune, export, nets-report, reproduce) import the learning layer inside the
function: it needs PyTorch, the optional ``bipedbc[train]`` extra, and every other command runs without it."""

from __future__ import annotations

import json
import os
import sys
from dataclasses import replace
from pathlib import Path

from bipedbc.control.bc.controller import BCController
from bipedbc.control.bc.model_dir import NETS, PRETRAINED, ModelDir, net_dirs, resolve_model
from bipedbc.core.errors import BipedbcError, ConfigError, DataError
from bipedbc.data.collect import collect
from bipedbc.data.dataset import info, validate
from bipedbc.evaluation.protocol import FULL_SEEDS, QUICK_SEEDS
from bipedbc.evaluation.provenance import provenance
from bipedbc.evaluation.results_table import STUDY_SCHEMA, load_results, write_results
from bipedbc.evaluation.robustness import (
    check_keys,
    check_measures,
    load_robustness,
    run_robustness,
    write_models_report,
    write_robustness_report,
)
from bipedbc.evaluation.suite import DEFAULT_BATCH, SuiteConfig, evaluate
from bipedbc.evaluation.threshold import contact_and_slip_thresholds, search_bounds
from bipedbc.robot.mjcf import MODEL_DIR, expected_model_files, write_model_files
from bipedbc.rollout.cluster import cluster_from
from bipedbc.rollout.controllers import controller_names, entry, make_controller
from bipedbc.rollout.episode import run_episode
from bipedbc.sim.limit import reference_limit
from bipedbc.sim.mismatch import parse_mismatch, robot_mismatch
from bipedbc.sim.pushes import format_push
from bipedbc.studies.bench import format_table, run_bench
from bipedbc.studies.demo import run_demo
from bipedbc.studies.teleop_report import run_teleop_report
from bipedbc.studies.tune_frc import run_tune_frc
from bipedbc.viz.render import render_video, view_episode


def _verdict(goal: dict) -> str:
    """The goal's verdict over the evaluation seeds (and the point estimate's, with one seed)."""
    point = {True: "met", False: "MISSED", None: "n/a"}[goal["met"]]
    v = goal.get("verdict", "not shown")
    ci = goal.get("ci")
    interval = "" if ci is None else f", 95 % interval [{ci[0]:.3g}, {ci[1]:.3g}]"
    return f"{v.upper() if v == 'missed' else v}{interval}; point estimate {point}"


def _invoked_as() -> str | None:
    """The command line as typed, as ``bipedbc ...`` (also for ``python -m bipedbc.cli ...``), for the results files;
    None when not run from the command line (from Python), where the caller names its own."""
    cli = ("bipedbc", os.path.join("bipedbc", "cli", "__main__.py"))
    return "bipedbc " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith(cli) else None


def _interrupted(command: str, kept: Path) -> int:
    print(f"bipedbc {command}: interrupted; what finished is kept in {kept}: rerun the same command to resume",
          file=sys.stderr)
    return 130


def _require_model(args) -> None:
    """A learned controller without --model is a usage error, caught before any episode runs."""
    if entry(args.controller).needs_model and args.model is None:
        raise ConfigError(f"--controller {args.controller} needs --model DIR (a directory with dcm/ and w/ from "
                          "bipedbc train), or --model pretrained")


def _robot(args) -> str:
    """The canonical mismatch of ``--robot`` and ``--mismatch`` together ('' for the nominal robot)."""
    return robot_mismatch(args.robot, args.mismatch).spec()


def _teleop_coupling(args):
    """``--controller`` as run_episode and the threshold search take it: the name, or for teleop with a
    non-default ``--coupling`` a factory of that loop."""
    if args.coupling == "default":
        return args.controller
    if args.controller != "teleop":
        raise ConfigError("--coupling is an option of --controller teleop (a cloned controller runs its model's)")
    operator = getattr(args, "operator", None)  # threshold has no --operator: the synthetic human
    return lambda: make_controller("teleop", seed=args.seed, operator=operator, coupling=args.coupling)


def cmd_simulate(args) -> int:
    _require_model(args)
    controller = _teleop_coupling(args)
    controller = controller if isinstance(controller, str) else controller()
    ep = run_episode(controller, args.push, args.duration, args.seed, args.sensing, record=True,
                     stop_after_loss=None if args.full else 0.5, model_dir=args.model, operator=args.operator,
                     mismatch=_robot(args), faults=args.fault)
    if args.coupling != "default":
        ep.summary["coupling"] = args.coupling
    ep.write(args.out, figure=not args.no_figure)
    s = ep.summary
    verdict = (f"balance LOST: {s['loss_reason']} at {s['loss_time_s']:.3f} s" if s["balance_lost"]
               else "balance kept")
    slip = f", foot slip at {s['slip_time_s']:.3f} s" if s["foot_slip"] else ""
    print(f"{s['controller']}: {verdict}{slip}; max trunk angle {s['max_trunk_angle_deg']:.2f} deg")
    if s["sim_warning"]:
        print(f"the simulation diverged at {s['sim_unstable_time_s']:.4f} s: {s['sim_warning']}")
    f = s["faults"]
    if f["injected"]:
        done = ", ".join(f"{k} {v}" for k, v in f.items() if k != "injected" and v) or "nothing"
        print(f"faults {','.join(f['injected'])}: the guard did {done}")
    print(f"wrote {args.out}/summary.json, timeseries.csv" + ("" if args.no_figure else ", episode.png"))
    if args.video:
        render_video(ep, args.video)
        print(f"wrote {args.video}")
    return 0


def cmd_view(args) -> int:
    _require_model(args)
    controller = _teleop_coupling(args)
    controller = controller if isinstance(controller, str) else controller()
    ep = run_episode(controller, args.push, args.duration, args.seed, args.sensing, record=True,
                     stop_after_loss=0.5, model_dir=args.model, operator=args.operator, mismatch=_robot(args),
                     faults=args.fault)
    if args.video:
        render_video(ep, args.video)
        print(f"wrote {args.video}")
        return 0
    view_episode(ep)
    return 0


def cmd_limit(args) -> int:
    results = [reference_limit(p) for p in args.push]
    if args.json:
        print(json.dumps(results if len(results) > 1 else results[0], indent=2))
        return 0
    for r in results:
        print(f"{r['push']}")
        if r["point_above_com_m"] is not None:
            print(f"  applied {r['point_above_com_m'] * 1000:.0f} mm above the CoM: acts as "
                  f"{r['moment_arm_factor']:.3f}x its force at the CoM")
        if r["reference_limit_N"] is None:
            print("  no limit: the push never pushes (or acts at the feet)")
            continue
        print(f"  reference limit: {r['reference_limit_N']:.2f} N (impulse {r['reference_limit_impulse_Ns']:.3f} N*s)")
        print(f"  static bound without lean: {r['static_no_lean_N']:.2f} N; with lean "
              f"{r['lean_m'] * 1000:.0f} mm: {r['static_lean_N']:.2f} N")
    print("assumptions: " + "; ".join(results[0]["assumptions"]))
    return 0


def cmd_threshold(args) -> int:
    _require_model(args)
    results = []
    for push in args.push:
        limit = reference_limit(push)["reference_limit_N"]
        start, cap = search_bounds(limit)
        r = contact_and_slip_thresholds(_teleop_coupling(args), push, args.sensing, args.seed, start=start,
                                        max_amp=cap, model_dir=args.model, mismatch=_robot(args), faults=args.fault)
        frac = {k.replace("_N", "_fraction_of_limit"): (v / limit if v is not None else None)
                for k, v in r.items() if k.endswith("_N")}
        results.append({"controller": args.controller, "push_shape": format_push(push.scaled(1.0)),
                        "sensing": args.sensing, "seed": args.seed, "reference_limit_N": limit,
                        "robot": args.robot, "mismatch": parse_mismatch(_robot(args)).as_dict(),
                        "faults": args.fault.split(",") if args.fault else [], **r, **frac})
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
    if not 0.0 <= args.beta <= 1.0:
        raise ConfigError("--beta must lie in [0, 1]")
    if args.dagger_model is not None:
        BCController(args.dagger_model)  # a missing or mismatched model fails here, before any episode runs
    stats = collect(args.out, args.episodes, args.seed, args.pushes, args.sensing, args.workers, args.resume,
                    dagger_model=args.dagger_model, beta=args.beta, operator_noise=args.operator_noise,
                    cluster=cluster_from(args.cluster), mismatch=_robot(args), randomise=args.randomise,
                    batch=args.batch, coupling=args.coupling, push_limits=args.push_limits)
    if stats["interrupted"]:
        print(f"interrupted: {args.out} holds {stats['episodes']} finished episodes; "
              "rerun the same command with --resume to continue", file=sys.stderr)
        return 130
    print(f"wrote {args.out}: {stats['episodes']} episodes ({stats['samples']} new samples, "
          f"{stats['losses']} new episodes ended in a loss)")
    return 0


def cmd_teleop_report(args) -> int:
    run_teleop_report(args.out, args.sensing, args.seed, args.workers)
    return 0


def cmd_dataset(args) -> int:
    if args.dataset_command == "info":
        d = info(args.file)
        if args.json:
            print(json.dumps(d, indent=2))
            return 0
        print(f"{d['file']}: {d['episodes']} episodes, {d['samples']} samples, {d['duration_s']:.1f} s at "
              f"{d['sample_period_s'] * 1000:.1f} ms; pushes {d['pushes']}, seed {d['seed']}; "
              f"{d['episodes_ending_in_loss']} episodes ended in a loss (truncated)")
        print("splits: " + ", ".join(f"{k} {v}" for k, v in d["splits"].items()))
        print("origins: " + ", ".join(f"{k} {v}" for k, v in d["origins"].items()) + f"; aborted {d['aborted']}")
        for key, st in d["columns"].items():
            mean = ", ".join(f"{v:.4g}" for v in st["mean"])
            std = ", ".join(f"{v:.4g}" for v in st["std"])
            print(f"  {key:<15} mean [{mean}]  std [{std}]")
        return 0
    if args.dataset_command == "export":
        from bipedbc.data.export import export_dataset

        r = export_dataset(args.file, args.format, args.out, operator=args.operator)
        print(f"{args.out}: {r['episodes']} episodes, {r['frames']} frames as {args.format} ({r['fps']:g} fps)")
        return 0
    problems = validate(args.file)
    if problems:
        raise DataError(f"{args.file}: {len(problems)} problem(s): " + "; ".join(problems[:5]))
    print(f"{args.file}: valid")
    return 0


def cmd_train(args) -> int:
    import torch

    from bipedbc.learning.config import ArchConfig, TrainConfig, default_for, load_config_override, to_dict
    from bipedbc.learning.onnx_check import export_fused_and_check
    from bipedbc.learning.train import train

    torch.set_num_threads(max(1, args.threads))
    try:
        override = load_config_override(args.config)
    except ConfigError as e:
        raise ConfigError(f"--config: {e}") from None
    nets = NETS if args.net == "both" else (args.net,)
    for net in nets:
        arch, cfg = default_for(net, args.arch)
        arch = ArchConfig.from_dict({**to_dict(arch), **override.get("arch", {}),
                                     **({"inputs": args.inputs} if args.inputs else {})})
        t = {**to_dict(cfg), **override.get("train", {})}
        if args.epochs is not None:
            t["epochs"] = args.epochs
        if args.seed is not None:
            t["seed"] = args.seed
        if args.operator is not None:
            t["operator"] = args.operator
        if args.w_lead is not None and net == "w":
            t["target_lead_s"] = args.w_lead / 1e3
        cfg = TrainConfig.from_dict(t)
        out = args.out / net if args.net == "both" else args.out
        r = train(args.data, net, arch, cfg, out, resume=args.resume)
        print(f"{net}: best epoch {r['best_epoch']} of {r['epochs']}, validation loss {r['val_loss']:.4g}; "
              f"saved in {out}")
    if args.net == "both":  # the controller runs ONNX only: make the directory usable as --model right away
        r = export_fused_and_check(args.out)
        print(f"{args.out}: wrote {r['onnx']} (both nets in one graph), max |ONNX - PyTorch| = "
              f"{r['max_abs_diff']:.2e}; use it as --controller bc --model {args.out}")
    return 0


def cmd_distill(args) -> int:
    import torch

    from bipedbc.learning.config import load_config_override
    from bipedbc.learning.distill import distill, graph_time_ms

    torch.set_num_threads(args.threads)
    try:
        override = load_config_override(args.config)
    except ConfigError as e:
        raise ConfigError(f"--config: {e}") from None
    train = override.setdefault("train", {})
    if args.epochs is not None:
        train["epochs"] = args.epochs
    if args.seed is not None:
        train["seed"] = args.seed
    teacher = resolve_model(args.teacher)
    r = distill(teacher, args.data, args.out, override, resume=args.resume)
    for net in NETS:
        print(f"{net}: best epoch {r[net]['best_epoch']} of {r[net]['epochs']}, validation loss "
              f"{r[net]['val_loss']:.4g} against the teacher's answers")
    t, s = graph_time_ms(teacher), graph_time_ms(args.out)
    print(f"one inference, median / p99: teacher {t['median']:.3f} / {t['p99']:.3f} ms, student "
          f"{s['median']:.3f} / {s['p99']:.3f} ms")
    print(f"{args.out}: use it as --controller bc --model {args.out}")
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

    run_nets_report(args.data, net_dirs(args.models), args.out)
    return 0


def cmd_export(args) -> int:
    from bipedbc.learning.onnx_check import export_and_check, export_fused_and_check

    for d in net_dirs(args.models):
        r = export_and_check(d, precision=args.precision)
        print(f"{d}: wrote {r['onnx']} ({r['precision']}), max |ONNX - PyTorch| = {r['max_abs_diff']:.2e} "
              f"on normalised outputs ({r['max_abs_diff_physical']:.2e} in physical units), {r['windows']} windows")
    for p in args.models:
        if args.precision == "float32" and ModelDir(p).is_complete:
            r = export_fused_and_check(p)
            print(f"{p}: wrote {r['onnx']} (both nets in one graph), max |ONNX - PyTorch| = {r['max_abs_diff']:.2e} "
                  f"on normalised outputs, {r['windows']} windows")
    return 0


def cmd_build_model(args) -> int:
    if args.check:
        stale = [n for n, text in expected_model_files().items()
                 if not (MODEL_DIR / n).exists() or (MODEL_DIR / n).read_text() != text]
        if stale:
            raise BipedbcError(f"MJCF out of date with core/params.py: {', '.join(stale)} (run: bipedbc build-model)")
        print("MJCF files match core/params.py")
        return 0
    for path in write_model_files():
        print(f"wrote {path}")
    return 0


def cmd_evaluate(args) -> int:
    batch = DEFAULT_BATCH if args.batch is None else args.batch
    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    bad = [c for c in controllers if c not in controller_names()]
    if bad or not controllers:
        raise ConfigError(f"--controllers: unknown {', '.join(bad) or '(empty)'}; "
                          f"choose from {', '.join(controller_names())}")
    parts = tuple(p.strip() for p in args.parts.split(",") if p.strip())
    known = ("pulses", "jerk", "ramps", "front", "impulse", "points")
    if not parts or any(p not in known for p in parts):
        raise ConfigError(f"--parts: choose from {', '.join(known)}")
    if "bc" in controllers and args.model is None:
        raise ConfigError("--controllers includes bc: give --model DIR (or --model pretrained)")
    seeds = args.eval_seeds or tuple(range(args.seed, args.seed + (QUICK_SEEDS if args.quick else FULL_SEEDS)))
    keys, measures = check_keys(args.variants), check_measures(args.measures)
    if (args.variants is not None or args.measures is not None) and not args.robustness:
        raise ConfigError("--variants and --measures are options of --robustness")
    robot = _robot(args)
    if args.robustness and (robot or args.fault):
        raise ConfigError("--robustness runs its own grid of robots: not with --robot hardware, --mismatch or --fault")
    kw = {"controllers": controllers, "model": resolve_model(args.model), "sensing": args.sensing,
          "seed": args.seed, "parts": parts, "evaluation_seeds": seeds, "mismatch": robot, "faults": args.fault,
          "coupling": args.coupling}
    cfg = SuiteConfig.quick(**kw) if args.quick else SuiteConfig(**kw)
    if args.widths is not None:
        cfg = replace(cfg, widths_ms=args.widths, series_widths_ms=tuple(w for w in cfg.series_widths_ms
                                                                        if w in args.widths))
    command = _invoked_as() or (f"bipedbc evaluate --controllers {args.controllers} --model {args.model} "
                                f"--out {args.out}")
    try:
        if args.robustness:
            if "bc" in controllers:
                BCController(cfg.model)  # a missing or mismatched model fails here, before any episode runs
            res = run_robustness(cfg, args.out, keys, args.workers, batch, cluster=cluster_from(args.cluster),
                                 command=command, measures=measures)
        else:
            res = evaluate(cfg, args.out, args.workers, command, batch=batch, cluster=cluster_from(args.cluster))
    except KeyboardInterrupt:
        return _interrupted("evaluate", args.out / "episodes")
    if args.robustness:
        for g in res["goals"]:
            print(f"[{g['verdict']}] {g['goal']}: worst {g['worst_variant']}, estimate {g['estimate']}")
        print(f"wrote {args.out / 'robustness.json'}, robustness.md and robustness.png "
              f"({res['timings']['total_s']:.0f} s)")
        return 0
    for g in res["goals"]:
        print(f"[{_verdict(g)}] {g['goal']}: {g['detail']}")
    print(f"wrote {args.out / 'results.json'} and {args.out / 'report.md'} ({res['timings']['total_s']:.0f} s)")
    return 0


def cmd_bench(args) -> int:
    model = resolve_model(args.model)

    BCController(model)
    r = run_bench(model, episodes=max(2, args.episodes), throughput_runs=not args.no_throughput,
                  with_studies=args.studies)
    r = {**provenance(), "command": "bipedbc " + " ".join(sys.argv[1:]), **r}
    if not args.json:
        print(format_table(r))
    print(json.dumps(r, indent=2))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(r, indent=2) + "\n")
    return 0


def cmd_reproduce(args) -> int:
    from bipedbc.studies.reproduce import choose_from_study, install_pretrained, reproduce, reproduce_seeds

    size = "full" if args.full else ("tiny" if args.tiny else "default")
    filters = None
    if args.xi_ref_filters is not None:
        try:
            filters = tuple(float(f) for f in args.xi_ref_filters.split(","))
        except ValueError:
            raise ConfigError(
                f"--xi-ref-filters: comma-separated cut-offs in Hz, not {args.xi_ref_filters!r}") from None
        if not all(0 <= f < float("inf") for f in filters):
            raise ConfigError(f"--xi-ref-filters: cut-offs must be >= 0 Hz, not {args.xi_ref_filters!r}")
    try:
        if args.seeds is not None:
            command = _invoked_as()
            r = reproduce_seeds(args.out, args.seeds, size, args.workers, args.sensing, inputs=args.inputs,
                                xi_ref_filters=filters, cluster=cluster_from(args.cluster), mismatch=_robot(args),
                                command=command, ensemble=args.ensemble, coupling=args.coupling,
                                randomise=args.randomise, push_limits=args.push_limits, w_lead_ms=args.w_lead,
                                side_by_side=args.side_by_side)
        else:
            r = reproduce(args.out, size, args.seed, args.workers, args.sensing, inputs=args.inputs,
                          xi_ref_filters=filters, cluster=cluster_from(args.cluster), mismatch=_robot(args),
                          randomise=args.randomise, ensemble=args.ensemble, coupling=args.coupling,
                          push_limits=args.push_limits, w_lead_ms=args.w_lead)
    except KeyboardInterrupt:
        return _interrupted("reproduce", args.out)
    if args.seeds is None:
        print(f"one training seed ({args.seed}): the verdicts below need the interval over several "
              "(bipedbc reproduce --seeds 0-2)")
    else:
        print(f"training seeds {r['finished_seeds']} of {r['training_seeds']}"
              + (f"; FAILED: {sorted(r['failed_seeds'])}" if r["failed_seeds"] else "")
              + f"; evaluation seeds {r['evaluation_seeds']}; {args.out / 'report.md'}")
    for g in r["goals"]:
        print(f"[{_verdict(g)}] {g['goal']}")
    if args.install_pretrained:
        dest = PRETRAINED.parent / ("pretrained_hardware" if args.robot == "hardware" else
                                    "pretrained_randomised" if args.randomise else "pretrained")
        source = None
        if args.seeds is not None:  # the study's final models scored alike, by the pipeline's selection rule
            try:
                source = choose_from_study(args.out, r, args.sensing, args.workers, True, cluster_from(args.cluster))
            except KeyboardInterrupt:
                return _interrupted("reproduce", args.out)
            print(f"chose training seed {source['training_seed']}'s final model (mean tuning score "
                  + ", ".join(f"seed {k} {v:.3f}" for k, v in source["mean_scores"].items())
                  + f"; {args.out / 'shipped.json'})")
        model = Path(source["model"] if source else r["final_model"])
        print(f"installed the final model as {install_pretrained(model, dest, source)}")
    return 0


def cmd_demo(args) -> int:
    run_demo(args.out, args.sensing, args.seed, resolve_model(args.model), video=not args.no_video,
             workers=args.workers)
    return 0


def cmd_tune_frc(args) -> int:
    run_tune_frc(args.controller, args.trials, args.out, args.storage, args.study, args.seed, args.workers,
                 cluster_from(args.cluster))
    return 0


def cmd_results(args) -> int:
    extra = (["--out", str(args.out)] if args.out != Path("docs/results.md") else []) + \
        (["--no-readme"] if args.no_readme else [])
    command = " ".join(["bipedbc results", str(args.results), *extra])
    figure = None
    res = load_results(args.results)
    if res.get("schema") == STUDY_SCHEMA and res.get("thresholds"):  # the study's figure, beside its results file
        from bipedbc.evaluation.report import study_figure

        name = study_figure(res["thresholds"], args.out.parent, f"{args.out.stem}_thresholds.png")
        figure = None if name is None else args.out.parent / name
    write_results(args.results, args.out, None if args.no_readme else args.readme, command, figure)
    print(f"wrote {args.out}" + ("" if args.no_readme else f" and the results block of {args.readme}"))
    return 0


def cmd_console(args) -> int:
    try:
        from bipedbc.console.app import run_console
        from bipedbc.console.session import ConsoleConfig
        from bipedbc.console.viewer import load_recording
    except ImportError as e:
        raise ConfigError(f"the console needs aiohttp: pip install 'bipedbc[console]' ({e})") from None
    if args.bench:
        from bipedbc.console.bench import run_console_bench

        r = {**provenance(), "command": "bipedbc " + " ".join(sys.argv[1:]),
             **run_console_bench(tuple(args.pushes), args.seed, args.sensing)}
        print(json.dumps(r, indent=2))
        if args.bench_out is not None:
            args.bench_out.parent.mkdir(parents=True, exist_ok=True)
            args.bench_out.write_text(json.dumps(r, indent=2) + "\n")
        return 0
    if args.view is not None:
        recording = load_recording(args.view, args.episode)
        run_console(None, args.host, args.port, not args.no_browser, recording=recording)
        return 0
    if args.out is None:
        raise ConfigError("console: --out DIR is required (or --view a recording)")
    cfg = ConsoleConfig(out=args.out, device=args.device, pushes=tuple(args.pushes), operator_name=args.operator_name,
                        seed=args.seed, sensing=args.sensing, time_scale=args.time_scale, board=args.board,
                        settle=args.settle, coupling=args.coupling)
    status = run_console(cfg, args.host, args.port, not args.no_browser)
    late = status["lateness_ms"]
    print(f"bipedbc console: {len(status['episodes'])} episodes in {status['dataset']}; last episode's lateness "
          f"median {late['median']:.3f} ms, p99 {late['p99']:.3f} ms, {status['ticks_late']} ticks late; "
          f"{sum(status['refused'].values())} messages refused")
    return 130 if status.get("interrupted") else 0


def cmd_robustness_report(args) -> int:
    docs = [load_robustness(p) for p in args.results]
    if len(docs) > 1:
        write_models_report(docs, [str(p) for p in args.results], args.out)
        print(f"wrote {args.out}")
        return 0
    write_robustness_report(docs[0], args.out)
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


COMMANDS = {
    "simulate": cmd_simulate,
    "view": cmd_view,
    "limit": cmd_limit,
    "threshold": cmd_threshold,
    "build-model": cmd_build_model,
    "train": cmd_train,
    "distill": cmd_distill,
    "export": cmd_export,
    "tune": cmd_tune,
    "nets-report": cmd_nets_report,
    "collect": cmd_collect,
    "dataset": cmd_dataset,
    "teleop-report": cmd_teleop_report,
    "demo": cmd_demo,
    "tune-frc": cmd_tune_frc,
    "evaluate": cmd_evaluate,
    "robustness-report": cmd_robustness_report,
    "bench": cmd_bench,
    "reproduce": cmd_reproduce,
    "results": cmd_results,
    "console": cmd_console,
}
