"""``bipedbc reproduce``: the whole study in one command.

1. collect teleoperated demonstrations with the synthetic operator (``bipedbc collect``);
2. train DCM Net and W Net (the paper's simulator MLPs, ``bipedbc train --net both --arch mlp``);
3. DAgger rounds: run the current BC in the loop with the operator as shadow labeller (blend beta),
   append those episodes to the dataset, retrain (``bipedbc collect --dagger-model``); plain
   behaviour cloning (round 0) is kept and evaluated too, so the report shows what DAgger changes;
4. pick the final model among the rounds (and, with ``--xi-ref-filters``, each round with cut-offs of a
   low-pass on DCM Net's output, written to the model's ``controller.json``) on FRC's tuning pushes
   (disjoint from the evaluation), the same rule that picked FRC's gains; every model is exported as one
   fused ONNX graph;
5. evaluate FRC, FRC-I, teleop and BC (``bipedbc evaluate``) and write the report.

Every step is resumable: rerun the same command after an interruption and finished steps are skipped
(datasets resume episode by episode, training from its last epoch, evaluation from its cached
episodes). Sizes: :data:`SIZES` (default: under 20 minutes on 2 cores; ``--full``: paper scale).
"""

from __future__ import annotations

import functools
import inspect
import json
import os
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from bipedbc.control.bc.model_dir import NETS, PRETRAINED, ModelDir
from bipedbc.control.coupling import named_coupling
from bipedbc.core.errors import BipedbcError, ConfigError
from bipedbc.data.collect import check_push_limits, collect
from bipedbc.evaluation.goals import goals_over_models
from bipedbc.evaluation.protocol import Case, SuiteConfig, build_cases, controller_spec
from bipedbc.evaluation.provenance import provenance
from bipedbc.evaluation.report import study_figure, study_jerk_front_figure
from bipedbc.evaluation.results_table import STUDY_GOALS_NOTE, estimate_cell, goal_rows, verdict_cell
from bipedbc.evaluation.study_table import THRESHOLDS_NOTE, thresholds_over_models, thresholds_table
from bipedbc.evaluation.suite import evaluate, run_cases
from bipedbc.learning.config import check_lead_ms
from bipedbc.rollout.pool import kept_workers, run_jobs
from bipedbc.sim.mismatch import SELECTION_STREAM, draw_mismatch
from bipedbc.studies.seed_processes import LOG_FILE, run_side_by_side
from bipedbc.studies.tune_frc import TUNING_PUSHES


@dataclass(frozen=True)
class StudySize:
    demos: int
    """Teleoperated episodes (4 pushes each, about 13 s)."""
    epochs: int
    train_windows: int
    """Windows per training epoch (TrainConfig.max_train_windows)."""
    dagger_rounds: tuple[tuple[int, float], ...]
    """(episodes, beta) per DAgger round, on one robot (the nominal one, or ``--robot``'s)."""
    evaluation: str
    """Suite size: "tiny", "quick" or "full" (SuiteConfig)."""
    evaluation_seeds: int = 5
    """Evaluation seeds 0 .. n-1, the same for every training seed (the irregular push set: seed 0)."""
    xi_ref_filters: tuple[float, ...] = (0.0,)
    """Cut-offs (Hz; 0 = none) of the low-pass on DCM Net's xi_ref tried with every round in the model
    selection (``--xi-ref-filters``; docs/bc.md "Filtering the cloned DCM reference"): the cloned xi_ref
    partly copies the robot's own DCM within a few ticks, which cancels equation 4's feedback; delaying
    that copy restores it, and makes the motion rougher. The selection rule sees resistance only, so it
    would always take a filter; the default offers none (the measured trade is in docs/bc.md). Tried
    from most to least filtering, so that a tie goes to the least filtering (then the later round)."""
    selection_pushes: tuple[str, ...] = TUNING_PUSHES
    """The tuning pushes the model selection scores every candidate on (a subset of FRC's)."""
    selection_robots: int = 4
    """With ``--randomise``: robots drawn from the randomisation ranges (:data:`~bipedbc.sim.mismatch.SELECTION_STREAM`,
    the same for every training seed) that the selection scores every candidate on besides the nominal robot. A
    model trained for a range of robots is chosen on that range: candidates within 0.024 of each other on the nominal
    robot differ by 3-4 N on the grid's heavier trunk and weaker motors (docs/robustness.md, "Choosing on the
    range")."""
    w_lead_s: float = 0.09
    """How far ahead of its window W Net learns the operator's W_ref (s; ``--w-lead``, TrainConfig.target_lead_s):
    the synthetic operator's wrench answers a felt force 60 ms late (its reflex) through a 30 ms low-pass, a
    person's reaction time that the student need not copy. 90 ms made the study meet every goal over three training
    seeds, the impulse goal among them (bc - frc [0.157, 0.2] N·s, against [-0.05, 0.02] with 0; docs/bc.md,
    "Cloning without the operator's reaction time"). DCM Net always learns xi_ref at the window's end."""
    randomised_dagger_rounds: tuple[tuple[int, float], ...] | None = None
    """The DAgger rounds with ``--randomise`` (None: ``dagger_rounds``). At the default size one robot's pipeline
    runs two rounds and a randomised one three: the model selection never chose a third round in the six pipelines
    of the nominal recipe with and without the W Net lead (docs/results/reproduce_seeds012.json and
    reproduce_seeds012_no_lead.json chose rounds 0-2), so two rounds give those studies' final models, byte for byte,
    in about 4 minutes less of `make reproduce`; on randomised robots it chose the third in five of six
    (reproduce_seeds012_randomised_latency_robust*.json)."""
    ensemble: int = 1
    """Initialisation seeds per round (``--ensemble``): the round's model is the mean of that many nets trained on
    its data, in one graph. On one dataset the initialisation alone moves a held force by up to 7 N; the mean of three
    kept every cell of the points part above 1.2x frc_i (docs/bc.md, "Where the spread comes from"). Costs K times
    the training and the tick's multiply-adds."""


SIZES = {
    "tiny": StudySize(demos=6, epochs=1, train_windows=4000, dagger_rounds=((4, 0.5),), evaluation="tiny",
                      evaluation_seeds=1, xi_ref_filters=(8.0, 0.0), selection_pushes=TUNING_PUSHES[1::4],
                      selection_robots=1),
    "default": StudySize(demos=100, epochs=8, train_windows=100_000,
                         dagger_rounds=((60, 0.5), (60, 0.3)),
                         randomised_dagger_rounds=((60, 0.5), (60, 0.3), (60, 0.2)), evaluation="quick"),
    "full": StudySize(demos=400, epochs=15, train_windows=200_000,
                      dagger_rounds=((150, 0.5), (150, 0.3), (150, 0.2)), evaluation="full", evaluation_seeds=10),
}


TRAIN_THREADS = 1
"""PyTorch threads per net. The two nets of a round train side by side, one per worker, and the model is the same
on any machine (a thread count that follows the cores would change the floating-point sums with them). Measured
on 2 cores (two epochs each, the default size, data loading included): W Net 10.6 s on two threads, 12.2 s on
one; DCM Net 6.5 s and 9.1 s. In the 3-seed study a round's training took about as long as one net after the
other on two threads had (W Net on one thread sets the pace): the gain is the machine-independent model, not
time."""


def _train_net(job: tuple) -> dict:
    """One net of one training round (a job of :func:`_train_rounds`)."""
    # the learning layer needs PyTorch (the bipedbc[train] extra): imported only when a round is trained
    import torch

    from bipedbc.learning.config import ArchConfig, TrainConfig, default_for, to_dict
    from bipedbc.learning.onnx_check import export_and_check
    from bipedbc.learning.train import train

    data, out, net, inputs, epochs, train_windows, seed, lead_s, progress = job
    threads = torch.get_num_threads()
    torch.set_num_threads(TRAIN_THREADS)
    try:
        arch, cfg = default_for(net, "mlp")
        arch = ArchConfig.from_dict({**to_dict(arch), "inputs": inputs})
        cfg = TrainConfig.from_dict({**to_dict(cfg), "epochs": epochs, "seed": seed,
                                     "max_train_windows": train_windows, "target_lead_s": lead_s})
        r = train(data, net, arch, cfg, Path(out) / net, resume=True, progress=progress)
        export_and_check(Path(out) / net)
    finally:
        torch.set_num_threads(threads)
    return {"out": out, "net": net, "best_epoch": r["best_epoch"], "epochs": r["epochs"], "val_loss": r["val_loss"]}


ENSEMBLE_SEED_STRIDE = 1000
"""Member j of a round's ensemble trains with seed ``seed + j * ENSEMBLE_SEED_STRIDE`` (member 0: the round's own
seed, so an ensemble of one is today's round)."""


def _train_rounds(data: Path, rounds: list[tuple[Path, str, int, float]], size: StudySize, seed: int, log,
                  workers: int = 2, progress: bool = True) -> None:
    """Train the rounds ``rounds`` ((model directory, inputs, members, W Net's target lead in s) each) on ``data``:
    every net of them a job, spread over ``workers`` processes (the first job shows its progress), then each round's
    fused graph. A round of K > 1 members trains K models (``ROUND/members/mJ``, initialisation seeds apart) and its
    graph is their mean."""
    from bipedbc.learning.onnx_check import export_ensemble_and_check, export_fused_and_check

    todo = []
    for out, inputs, k, lead in rounds:
        if (out / "done.json").exists():
            was = json.loads((out / "done.json").read_text()).get("w_lead_s", 0.0)
            if was != lead:
                raise ConfigError(f"{out} was trained with --w-lead {was * 1e3:g}, not {lead * 1e3:g}: resume with "
                                  "the same, or start the study in another directory")
            log(f"  {out}: trained (skipped)")
        else:
            todo.append((out, inputs, k, lead))

    def members(out: Path, k: int) -> list[tuple[Path, int]]:
        if k == 1:
            return [(out, seed)]
        return [(out / "members" / f"m{j}", seed + j * ENSEMBLE_SEED_STRIDE) for j in range(k)]

    nets = [(m, inputs, net, s, lead if net == "w" else 0.0)
            for out, inputs, k, lead in todo for m, s in members(out, k) for net in NETS]
    jobs = [(str(data), str(m), net, inputs, size.epochs, size.train_windows, s, lead, progress and i == 0)
            for i, (m, inputs, net, s, lead) in enumerate(nets)]
    for r in run_jobs(_train_net, jobs, workers, ordered=True):
        out = Path(r["out"])
        name = "" if len(nets) == len(NETS) else (
            f"{out.parents[1].name}/{out.name} " if out.parent.name == "members" else f"{out.name} ")
        log(f"  {name}{r['net']}: best epoch {r['best_epoch']} of {r['epochs']}, validation loss {r['val_loss']:.4g}")
    for out, _, k, lead in todo:
        if k == 1:
            export_fused_and_check(out)
        else:
            export_ensemble_and_check(out, [m for m, _ in members(out, k)])
        (out / "done.json").write_text(json.dumps({"data": str(data), "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                                   "members": k, "w_lead_s": lead}) + "\n")


def filtered_candidate(model: Path, out: Path, xi_ref_filter_hz: float) -> Path:
    """``model`` (a trained round) with a low-pass on DCM Net's xi_ref, as a model directory of its own:
    hard links to its fused ONNX graph and the nets' model.json, plus ``controller.json``. The round's
    own directory is never changed (its content hash keys cached episodes)."""
    if xi_ref_filter_hz == 0:
        return model
    dest = out / f"{model.name}_xi{xi_ref_filter_hz:g}hz"
    src, dst = ModelDir(model), ModelDir(dest)
    for source, target in zip([src.fused_onnx, *map(src.meta, NETS)], [dst.fused_onnx, *map(dst.meta, NETS)],
                              strict=True):
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.exists():
            target.unlink()
        try:
            os.link(source, target)
        except OSError:
            shutil.copy2(source, target)
    dst.controller_file.write_text(json.dumps(
        {"xi_ref_filter_hz": xi_ref_filter_hz, "w_ref_filter_hz": 0.0,
         "note": f"nets of {model.name} (bipedbc reproduce model selection)"}) + "\n")
    return dest


def selection_robots(k: int) -> tuple[str, ...]:
    """The ``k`` robots a randomised study's selection scores on besides the nominal one (mismatch specs)."""
    return tuple(draw_mismatch(j, SELECTION_STREAM).spec() for j in range(k))


def _study_selection_robots(size: StudySize, randomise: bool) -> tuple[str, ...]:
    """The extra robots the selection of a study of ``size`` scores on: ``size.selection_robots`` when it trained on
    randomised robots, none otherwise."""
    return selection_robots(size.selection_robots) if randomise else ()


def _randomised_robots(n: int) -> str:
    return f"{n} randomised robot{'s' if n > 1 else ''}"


def select_model(candidates: list[Path], out: Path, sensing: str, seed: int, workers: int, progress: bool,
                 cluster: str | None = None, pushes: tuple[str, ...] = TUNING_PUSHES, mismatch: str = "",
                 evaluation_seed: int = 0, robots: tuple[str, ...] = ()) -> dict:
    """Pick the model to evaluate as FRC's gains were picked: the highest mean fraction of the reference
    limit survived on ``pushes`` (default ``tune_frc.TUNING_PUSHES``: widths and a rise time the evaluation
    never uses), so the choice cannot be fitted to the evaluation. Ties go to the later candidate in the list.
    ``mismatch``: the robot the candidates are scored on (the one they were trained for); ``robots``: more robots
    (mismatch specs; a randomised study's :func:`selection_robots`), the score then the mean over all of them.
    The searches run on ``evaluation_seed``'s sensor noise (every pipeline selects on seed 0; ``seed`` names the
    run only)."""
    on = (mismatch, *robots)
    cases_by_model = {str(m): [[Case("select", "threshold", controller_spec("bc", str(m), robot), p,
                                     seed=evaluation_seed) for p in pushes] for robot in on]
                      for m in candidates}
    all_cases = [c for per_robot in cases_by_model.values() for cs in per_robot for c in cs]
    results = run_cases(all_cases, SuiteConfig(sensing=sensing, seed=seed), out, workers, progress, cluster=cluster)

    def fraction(r: dict) -> float:
        first = r["contact_loss_N"] if r["contact_loss_N"] is not None else 4 * r["reference_limit_N"]
        return (first - 1) / r["reference_limit_N"]

    rows = []
    for m, per_robot in cases_by_model.items():
        fr = [[fraction(results[c.key]) for c in cs] for cs in per_robot]
        by_push = [sum(col) / len(col) for col in zip(*fr, strict=True)]
        row = {"model": m, "score": sum(by_push) / len(by_push), "fractions": dict(zip(pushes, by_push, strict=True))}
        if robots:
            row["robot_scores"] = {robot or "nominal": sum(f) / len(f) for robot, f in zip(on, fr, strict=True)}
        rows.append(row)
    best = max(reversed(rows), key=lambda r: r["score"])
    rule = "max mean fraction of the limit survived on the tuning pushes"
    if robots:
        rule += f", over {'the nominal robot' if not mismatch else mismatch} and {_randomised_robots(len(robots))}"
    return {"rule": rule, "pushes": list(pushes), **({"robots": list(on)} if robots else {}), "candidates": rows,
            "chosen": best["model"]}


def _w_lead_s(size_name: str, w_lead_ms: float | None) -> float:
    """StudySize.w_lead_s of a run: ``--w-lead`` (ms, checked), or the size's when it is not given."""
    return SIZES[size_name].w_lead_s if w_lead_ms is None else check_lead_ms(w_lead_ms) / 1e3


def _check_recipe(mismatch: str, randomise: bool, coupling: str) -> None:
    """Refuse a robot recipe that is not one (ConfigError): one robot or randomised robots, a known coupling."""
    if mismatch and randomise:
        raise ConfigError("reproduce: give --robot/--mismatch or --randomise, not both")
    named_coupling(coupling)


def _keeping_workers(pipeline):
    """``pipeline`` with one worker pool for all its steps on this machine (:func:`~bipedbc.rollout.pool.kept_workers`;
    on a cluster the episodes run as Ray tasks)."""
    signature = inspect.signature(pipeline)

    @functools.wraps(pipeline)
    def run(*args, **kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        with kept_workers(bound.arguments["workers"] if bound.arguments["cluster"] is None else 1):
            return pipeline(*args, **kwargs)
    return run


@_keeping_workers
def reproduce(out: Path, size_name: str = "default", seed: int = 0, workers: int = 2, sensing: str = "realistic",
              progress: bool = True, inputs: str = "robot+felt",
              xi_ref_filters: tuple[float, ...] | None = None, cluster: str | None = None,
              store: Path | None = None, mismatch: str = "", randomise: bool = False,
              comparisons: bool = True, ensemble: int = 1, coupling: str = "default",
              push_limits: str = "nominal", w_lead_ms: float | None = None) -> dict:
    """The whole study for one training seed. With ``cluster`` the episodes (collection, DAgger rounds, model
    selection, evaluation) run as Ray tasks and the training on this machine; the model directories must then
    be readable at the same path on every node (docs/scaling.md). ``store``: where the evaluation caches its
    episodes and cases (default: its own directory; a multi-seed study shares one). ``mismatch`` (a canonical spec,
    ``--robot hardware``): the robot every step runs on, demonstrations to evaluation, as a lab would train a model
    for its own robot. ``randomise``: demonstrations and DAgger rounds on robots drawn from the mismatch grid
    (``collect --randomise``), the selection and the evaluation on the nominal robot. ``comparisons``: also train
    the paper's design (nine robot features) and evaluate it and the plain-cloning round 0 on pulses and ramps,
    for the report's step-by-step table; a multi-seed study does that for its first training seed only.
    ``ensemble``: initialisation seeds per round (StudySize.ensemble; the paper's design stays one model).
    ``coupling``: the teleoperated loop's equation-4 coupling (a name of COUPLINGS), for the demonstrations, the
    DAgger rounds (whose operator runs the model's) and the teleop baseline of the evaluation. ``push_limits``: what
    the demonstrations' and DAgger rounds' push amplitudes are fractions of (``data.push_limits.PUSH_LIMITS``).
    ``w_lead_ms``: StudySize.w_lead_s in ms (None: the size's)."""
    _check_recipe(mismatch, randomise, coupling)
    check_push_limits(push_limits)
    size = replace(SIZES[size_name], w_lead_s=_w_lead_s(size_name, w_lead_ms))
    if xi_ref_filters is not None:
        size = replace(size, xi_ref_filters=tuple(sorted(set(xi_ref_filters), reverse=True)))
    if not isinstance(ensemble, int) or ensemble < 1:
        raise ConfigError(f"--ensemble: a number of models per round (1 or more), not {ensemble!r}")
    size = replace(size, ensemble=ensemble)
    if randomise and size.randomised_dagger_rounds is not None:
        size = replace(size, dagger_rounds=size.randomised_dagger_rounds)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    lines: list[str] = []

    def log(msg: str) -> None:
        print(msg, flush=True)
        lines.append(msg)

    def step(name: str, t: float) -> None:
        timings[name] = time.perf_counter() - t

    data = out / "demos.h5"
    log(f"[1/5] demonstrations: {size.demos} teleoperated episodes -> {data}")
    t = time.perf_counter()
    s = collect(data, size.demos, seed=seed, sensing=sensing, workers=workers, resume=data.exists(), progress=progress,
                cluster=cluster, mismatch=mismatch, randomise=randomise, coupling=coupling, push_limits=push_limits)
    if s["interrupted"]:
        raise KeyboardInterrupt
    step("collect", t)
    log(f"[2/5] behaviour cloning (round 0): paper MLPs, {size.epochs} epochs, inputs {inputs}")
    t = time.perf_counter()
    models = out / "models"
    paper = comparisons and inputs != "robot"  # the paper's design differs from round 0 only with other inputs
    if paper:
        log("      and the paper's design for comparison: the nine robot features, plain cloning")
    # the paper's design stays plain cloning: one model, W_ref at the window's end
    first = [(models / "round0", inputs, size.ensemble, size.w_lead_s)] + (
        [(models / "paper", "robot", 1, 0.0)] if paper else [])
    _train_rounds(data, first, size, seed, log, workers, progress)
    step("train_round0", t)
    total = size.demos
    for r, (episodes, beta) in enumerate(size.dagger_rounds, start=1):
        log(f"[3/5] DAgger round {r}: {episodes} episodes with round {r - 1} in the loop (beta {beta}), retrain")
        t = time.perf_counter()
        total += episodes
        s = collect(data, total, seed=seed, sensing=sensing, workers=workers, resume=True, progress=progress,
                    dagger_model=str(models / f"round{r - 1}"), beta=beta, cluster=cluster, mismatch=mismatch,
                    randomise=randomise, coupling=coupling, push_limits=push_limits)
        if s["interrupted"]:
            raise KeyboardInterrupt
        _train_rounds(data, [(models / f"round{r}", inputs, size.ensemble, size.w_lead_s)], size, seed, log, workers,
                      progress)
        step(f"dagger_round{r}", t)
    log("[4/5] model selection on the FRC tuning pushes (disjoint from the evaluation's)"
        + (f", on the nominal robot and {_randomised_robots(size.selection_robots)}" if randomise else ""))
    t = time.perf_counter()
    candidates = [filtered_candidate(models / f"round{r}", out / "candidates", hz)
                  for r in range(len(size.dagger_rounds) + 1) for hz in size.xi_ref_filters]
    selection = select_model(candidates, out / "selection", sensing, seed, workers, progress, cluster,
                             size.selection_pushes, mismatch,
                             robots=_study_selection_robots(size, randomise))
    final = Path(selection["chosen"])
    for c in selection["candidates"]:
        log(f"  {Path(c['model']).name}: mean fraction of the limit {c['score']:.3f}")
    log(f"  final model: {final} (bc.onnx: both nets in one graph)")
    step("select", t)
    log("[5/5] evaluation: frc, frc_i, teleop, bc (final model)"
        + ("; plain-cloning models on pulses and ramps" if comparisons else ""))
    t = time.perf_counter()
    make = _suite_maker(size)
    cfg = _suite(size, sensing, mismatch, coupling, ("frc", "frc_i", "bc", "teleop"), str(final))
    command = (f"bipedbc reproduce --out {out}" + {"default": "", "full": " --full", "tiny": " --tiny"}[size_name]
               + ("" if inputs == "robot+felt" else f" --inputs {inputs}")
               + ("" if xi_ref_filters is None else f" --xi-ref-filters {','.join(f'{f:g}' for f in xi_ref_filters)}")
               + (f" --mismatch {mismatch}" if mismatch else "") + (" --randomise" if randomise else "")
               + (f" --ensemble {ensemble}" if ensemble != 1 else "")
               + (f" --coupling {coupling}" if coupling != "default" else "")
               + (f" --push-limits {push_limits}" if push_limits != "nominal" else "")
               + (f" --w-lead {w_lead_ms:g}" if w_lead_ms is not None else ""))
    res = evaluate(cfg, out / "evaluation", workers, command, progress, cluster=cluster, store=store)
    plain = {"round0": models / "round0"} if comparisons else {}
    if paper:
        plain["paper"] = models / "paper"
    res0 = {}
    for name, model in plain.items():
        cfg0 = make(controllers=("bc",), model=str(model), sensing=sensing, seed=0, parts=("pulses", "ramps"),
                    evaluation_seeds=tuple(range(size.evaluation_seeds)), mismatch=mismatch)
        res0[name] = evaluate(cfg0, out / f"evaluation_{name}", workers, command + f" ({name} model)", progress,
                              cluster=cluster, store=store)
    step("evaluate", t)
    timings["total"] = time.perf_counter() - t0
    summary = {"size": size_name, "study": asdict(size), "inputs": inputs, "seed": seed, "sensing": sensing,
               "mismatch": mismatch, "randomise": randomise, "coupling": coupling, "push_limits": push_limits,
               "evaluation_seeds": res["evaluation_seeds"], "final_model": str(final), "selection": selection,
               "timings_s": timings, "goals": res["goals"]}
    (out / "reproduce.json").write_text(json.dumps(summary, indent=2) + "\n")
    _write_report(out, summary, res, res0)
    log(f"wrote {out / 'report.md'} ({timings['total'] / 60:.1f} min)")
    return summary


def _suite_maker(size: StudySize):
    """The SuiteConfig constructor of ``size``'s evaluation ("tiny", "quick" or "full")."""
    return {"tiny": SuiteConfig.tiny, "quick": SuiteConfig.quick, "full": SuiteConfig}[size.evaluation]


def _suite(size: StudySize, sensing: str, mismatch: str, coupling: str, controllers: tuple[str, ...],
           model: str | None = None) -> SuiteConfig:
    """The suite a pipeline's final evaluation runs (its size's, on evaluation seeds 0..N-1)."""
    return _suite_maker(size)(controllers=controllers, model=model, sensing=sensing, seed=0,
                evaluation_seeds=tuple(range(size.evaluation_seeds)), mismatch=mismatch, coupling=coupling)


def baseline_cases(store: Path, size_name: str, sensing: str, mismatch: str, coupling: str, workers: int) -> None:
    """Every case of the baselines (frc, frc_i, teleop) that each pipeline's evaluation runs, into the study's
    shared ``store``: the same cases, so each pipeline finds them there (batched equals serial: a case's result does
    not depend on the cases it ran beside)."""
    cfg = _suite(SIZES[size_name], sensing, mismatch, coupling, ("frc", "frc_i", "teleop"))
    print(f"baselines: {len(build_cases(cfg))} cases of frc, frc_i, teleop -> {store}", flush=True)
    t = time.perf_counter()
    run_cases(build_cases(cfg), cfg, store, workers, progress=False)
    print(f"baselines: done ({(time.perf_counter() - t) / 60:.1f} min)", flush=True)


def _write_report(out: Path, summary: dict, res: dict, res0: dict) -> None:
    ev = (out / "evaluation" / "report.md").read_text()
    for fig in ("fig13", "fig14", "fig15", "ramps", "front"):
        ev = ev.replace(f"]({fig}", f"](evaluation/{fig}")
    t = summary["timings_s"]
    inputs = summary["inputs"]
    cols = ([("paper", "paper's design: 9 features, plain cloning")] if "paper" in res0 else []) + \
        ([("round0", f"{inputs}, plain cloning")] if "round0" in res0 else []) + \
        [("final", f"{inputs}, final ({Path(summary['final_model']).name})")]
    L = ["# bipedbc reproduce", "",
         f"Size `{summary['size']}`: {json.dumps(summary['study'])}; network inputs `{inputs}`; seed "
         f"{summary['seed']}; sensing {summary['sensing']}.",
         "Timings (s): " + ", ".join(f"{k} {v:.0f}" for k, v in t.items()) + ".", "",
         "## The learned controllers step by step", "",
         "First amplitude with loss of foot contact or a fall (fraction of the reference limit); the FRC "
         "and teleop columns of the tables below are the baselines."
         + ("" if "round0" in res0 else " The comparison models (plain cloning, the paper's design) are evaluated "
            "for the study's first training seed only."), "",
         "| push | " + " | ".join(c[1] for c in cols) + " |", "|---|" + "---|" * len(cols)]
    base = res0.get("round0", {"pulses": [r for r in res["pulses"] if r["controller"] == "bc"],
                               "ramps": [r for r in res["ramps"] if r["controller"] == "bc"]})

    def cell(rows, r0):
        key = ("width_ms", "series") if "width_ms" in r0 else ("rise_s",)
        r = next((x for x in rows if x["controller"] == "bc" and all(x[k] == r0[k] for k in key)), None)
        return "—" if r is None or r["contact_loss_N"] is None else \
            f"{r['contact_loss_N']} N ({r['contact_loss_fraction']:.2f})"

    for r0 in base["pulses"] + base["ramps"]:
        part = "pulses" if "width_ms" in r0 else "ramps"
        cells = [cell((res if name == "final" else res0[name])[part], r0) for name, _ in cols]
        L.append(f"| {r0['push']} | " + " | ".join(cells) + " |")
    sel = summary["selection"]
    L += ["", f"Model selection ({sel['rule']}; round 0 is plain cloning, round k has k DAgger rounds; "
          "_xiFhz: with a low-pass at F Hz on DCM Net's xi_ref):", "",
          "| model | score | " + " | ".join(sel["candidates"][0]["fractions"]) + " |",
          "|---|---|" + "---|" * len(sel["candidates"][0]["fractions"])]
    for c in sel["candidates"]:
        mark = " (chosen)" if c["model"] == sel["chosen"] else ""
        L.append(f"| {Path(c['model']).name}{mark} | {c['score']:.3f} | "
                 + " | ".join(f"{v:.2f}" for v in c["fractions"].values()) + " |")
    if sel.get("robots"):
        L += ["", "Fractions are means over the robots " + ", ".join(
                  f"{'' if i == 0 else f'robot {i} '}`{r or 'nominal'}`" for i, r in enumerate(sel["robots"]))
              + "; the score on each robot:", "",
              "| model | " + " | ".join(r or "nominal" if i == 0 else f"robot {i}" for i, r in enumerate(sel["robots"]))
              + " |",
              "|---|" + "---|" * len(sel["robots"])]
        L += [f"| {Path(c['model']).name} | " + " | ".join(f"{v:.3f}" for v in c["robot_scores"].values()) + " |"
              for c in sel["candidates"]]
    L += ["", ev.split("\n", 1)[1]]
    (out / "report.md").write_text("\n".join(L) + "\n")




def reproduce_seeds(out: Path, seeds: tuple[int, ...], size_name: str = "default", workers: int = 2,
                    sensing: str = "realistic", progress: bool = True, inputs: str = "robot+felt",
                    xi_ref_filters: tuple[float, ...] | None = None, cluster: str | None = None,
                    mismatch: str = "", command: str | None = None, ensemble: int = 1,
                    coupling: str = "default", randomise: bool = False, push_limits: str = "nominal",
                    w_lead_ms: float | None = None, side_by_side: bool = False) -> dict:
    """K independent pipelines (one per training seed: demonstrations, training, DAgger, model selection), every
    final model and the baselines evaluated on the same suite and evaluation seeds (one shared store, so each
    baseline case runs once); the goals judged over all of them. Writes OUT/seed_K/ per seed, OUT/results.json
    and OUT/report.md. A seed whose pipeline fails is reported as failed, never left out silently; a rerun
    resumes seed by seed (each pipeline resumes step by step). ``randomise`` and ``coupling``: as for
    :func:`reproduce`, in every pipeline; so are ``push_limits`` and ``w_lead_ms``. ``side_by_side`` (on one
    machine, with more than one seed): the pipelines run at once, a process each, after the baselines' cases
    (:mod:`bipedbc.studies.seed_processes`: the same results; faster with cores to spare); otherwise one after
    another."""
    _check_recipe(mismatch, randomise, coupling)  # here, before any pipeline, not as every seed failing
    check_push_limits(push_limits)
    lead_s = _w_lead_s(size_name, w_lead_ms)
    out.mkdir(parents=True, exist_ok=True)
    store = out / "evaluation_store"
    done: dict[int, dict] = {}
    failed: dict[int, str] = {}
    t0 = time.perf_counter()
    def pipeline(k: int, show_progress: bool) -> tuple[tuple, dict]:
        return ((out / f"seed_{k}", size_name, k, workers, sensing, show_progress, inputs, xi_ref_filters, cluster,
                 store, mismatch, randomise),
                {"comparisons": k == seeds[0], "ensemble": ensemble, "coupling": coupling,
                 "push_limits": push_limits, "w_lead_ms": w_lead_ms})

    if side_by_side and cluster is None and len(seeds) > 1:
        print(f"training seeds {', '.join(map(str, seeds))} side by side, a process each (logs in "
              f"{out}/seed_K/{LOG_FILE}), after the baselines' cases", flush=True)
        tasks = {"baselines": (baseline_cases, (store, size_name, sensing, mismatch, coupling, workers), {},
                               out / "baselines")}
        tasks |= {f"seed {k}": (reproduce, *pipeline(k, False), out / f"seed_{k}") for k in seeds}
        outcomes = run_side_by_side(tasks)
        if not outcomes["baselines"]["ok"]:
            print(f"baselines failed ({outcomes['baselines']['error']}); each pipeline ran its own", flush=True)
        for k in seeds:
            if outcomes[f"seed {k}"]["ok"]:
                done[k] = json.loads((out / f"seed_{k}" / "reproduce.json").read_text())
            else:
                failed[k] = outcomes[f"seed {k}"]["error"]
                print(f"training seed {k} failed: {failed[k]}", flush=True)
    else:
        for k in seeds:
            print(f"=== training seed {k} ({list(seeds).index(k) + 1} of {len(seeds)}) ===", flush=True)
            args, kwargs = pipeline(k, progress)
            try:
                done[k] = reproduce(*args, **kwargs)
            except BipedbcError as e:
                failed[k] = str(e)
                print(f"training seed {k} failed: {e}", flush=True)
    results = {k: json.loads((out / f"seed_{k}" / "evaluation" / "results.json").read_text()) for k in done}
    goals = goals_over_models([results[k] for k in sorted(results)]) if results else []
    study = {"schema": "bipedbc.reproduce_seeds/1", "size": size_name, "inputs": inputs, "sensing": sensing,
             "mismatch": mismatch, "randomise": randomise, "coupling": coupling, "push_limits": push_limits,
             "w_lead_s": lead_s,
             "command": command or f"bipedbc reproduce --seeds {','.join(map(str, seeds))} --out {out}",
             "training_seeds": list(seeds), "finished_seeds": sorted(done), "failed_seeds": failed,
             "evaluation_seeds": results[min(results)]["evaluation_seeds"] if results else [],
             "goals": goals, "thresholds": thresholds_over_models(results) if results else [],
             **provenance(), "total_s": time.perf_counter() - t0,
             "per_seed": {str(k): {"final_model": d["final_model"], "results": f"seed_{k}/evaluation/results.json",
                                   "goals": [{x: g.get(x) for x in ("goal", "verdict", "estimate", "ci", "met")}
                                             for g in d["goals"]]} for k, d in sorted(done.items())}}
    (out / "results.json").write_text(json.dumps(study, indent=2) + "\n")
    _write_study_report(out, study, results)
    return study


def _write_study_report(out: Path, study: dict, results: dict) -> None:
    seeds, ev = study["finished_seeds"], study["evaluation_seeds"]
    L = ["# bipedbc reproduce, several training seeds", "",
         f"Size `{study['size']}`, inputs `{study['inputs']}`, sensing {study['sensing']}; training seeds "
         f"{study['training_seeds']} ({len(seeds)} finished), evaluation seeds {ev}; run {study['created_utc']}, "
         f"commit {(study.get('git_commit') or 'unknown')[:10]}; {study['total_s'] / 60:.1f} min.", ""]
    if study["failed_seeds"]:
        L += ["**Failed pipelines** (not in the aggregate, listed so they are not lost):", ""]
        L += [f"- training seed {k}: {msg}" for k, msg in study["failed_seeds"].items()] + [""]
    L += ["## Goals over every training seed and evaluation seed", "", STUDY_GOALS_NOTE, "", *goal_rows(study["goals"])]
    if study["thresholds"]:
        L += ["", "## Thresholds over every training seed and evaluation seed", "", THRESHOLDS_NOTE, "",
              *thresholds_table(study["thresholds"])]
        fig = study_figure(study["thresholds"], out)
        if fig:
            L += ["", f"![thresholds over the seeds]({fig})"]
    fig = study_jerk_front_figure([results[k] for k in sorted(results)], out)
    if fig:
        L += ["", "Jerk (every training x evaluation seed a point, the mean and its nested interval) and the "
                  "resistance-smoothness front (the FRC family's members, frc and bc on every seed):", "",
              f"![jerk and front over the seeds]({fig})"]
    L += ["", "## Per training seed", "", "| goal | " + " | ".join(f"seed {k}" for k in seeds) + " |",
          "|---|" + "---|" * len(seeds)]
    for g in study["goals"]:
        cells = []
        for k in seeds:
            mine = next((x for x in study["per_seed"][str(k)]["goals"] if x["goal"] == g["goal"]), None)
            cells.append("" if mine is None else f"{verdict_cell(mine)} {estimate_cell(mine)}")
        L.append(f"| {g['goal']} | " + " | ".join(cells) + " |")
    L += ["", "Each seed's pipeline and evaluation: `seed_K/report.md`."]
    (out / "report.md").write_text("\n".join(L) + "\n")


SHIP_SEEDS = (0, 1, 2)
"""The evaluation seeds the study's final models are scored on, one score each, to choose the model to ship."""


def choose_from_study(out: Path, study: dict, sensing: str, workers: int, progress: bool,
                      cluster: str | None = None, seeds: tuple[int, ...] = SHIP_SEEDS) -> dict:
    """The model a study ships: its training seeds' final models scored by the pipeline's own selection rule
    (:func:`select_model`: the mean fraction of the limit survived on the tuning pushes, never the evaluation's),
    on the same evaluation ``seeds`` for all, the mean over seeds deciding. Writes ``OUT/shipped.json``."""
    finals = {int(k): Path(d["final_model"]) for k, d in study["per_seed"].items()}
    pushes = SIZES[study["size"]].selection_pushes
    seeds = seeds[:SIZES[study["size"]].evaluation_seeds]
    if not finals:
        raise BipedbcError("no training seed of the study finished: there is no model to ship")
    scores: dict[int, list[float]] = {k: [] for k in finals}
    robots = _study_selection_robots(SIZES[study["size"]], bool(study.get("randomise")))
    for s in seeds:
        sel = select_model(list(finals.values()), out / "ship_selection", sensing, s, workers, progress, cluster,
                           pushes, study["mismatch"], evaluation_seed=s, robots=robots)
        for k, m in finals.items():
            scores[k].append(next(c["score"] for c in sel["candidates"] if c["model"] == str(m)))
    mean = {k: sum(v) / len(v) for k, v in scores.items()}
    chosen = max(sorted(mean), key=lambda k: mean[k])  # ties to the lowest training seed
    shipped = {"rule": "max mean fraction of the limit survived on the tuning pushes (the pipeline's selection "
                       "rule), averaged over evaluation seeds", "evaluation_seeds": list(seeds),
               "pushes": list(pushes), "scores": {str(k): v for k, v in scores.items()},
               "mean_scores": {str(k): v for k, v in mean.items()}, "training_seed": chosen,
               "model": str(finals[chosen]), "study": str(out / "results.json"), "study_command": study["command"],
               "study_commit": study.get("git_commit"), "training_seeds": study["finished_seeds"]}
    (out / "shipped.json").write_text(json.dumps(shipped, indent=2) + "\n")
    return shipped


def install_pretrained(model: Path, dest: Path = PRETRAINED, source: dict | None = None) -> Path:
    """Copy what inference needs (both nets' model.json, the fused bc.onnx and controller.json, if any)
    into the package."""
    src, dst = ModelDir(model), ModelDir(dest)
    for net in NETS:
        dst.net(net).mkdir(parents=True, exist_ok=True)
        shutil.copy2(src.meta(net), dst.meta(net))
    shutil.copy2(src.fused_onnx, dst.fused_onnx)
    dst.controller_file.unlink(missing_ok=True)
    if src.controller_file.exists():
        shutil.copy2(src.controller_file, dst.controller_file)
    (dest / "SOURCE.json").write_text(json.dumps({"from": str(model), "installed": time.strftime("%Y-%m-%d"),
                                                  **({"chosen_from": source} if source else {})}, indent=1) + "\n")
    return dest
