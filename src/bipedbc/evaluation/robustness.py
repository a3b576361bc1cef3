"""``bipedbc evaluate --robustness``: every controller on robots that differ from its model, one mismatch at a
time (each key of :data:`~bipedbc.sim.mismatch.KEYS` at a low and a high value of :data:`GRID`), and on the
hardware-like variant; each measure as a fraction of the controller's own value on the nominal robot.

The measures: the 100 ms and 500 ms pulse thresholds and the 1 s ramp-and-hold peak (the suite's searches,
on the same 1 N grid, cached and resumable like every evaluation), and the standing torque jitter. The grid's
values are the keys' own (``Key.grid``). Each is
measured on every evaluation seed; a variant's value is the median over the seeds, and its fraction of nominal
gets a 95 % bootstrap interval over the seeds' paired ratios. Goals (issue 17): under every single mismatch, bc
no more than 1 N below frc on the 100 ms pulse and at least 1.3x frc_i on the 1 s ramp-and-hold."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from bipedbc.core.errors import ConfigError
from bipedbc.evaluation.calmness import standing_torque_jitter
from bipedbc.evaluation.protocol import PUSH_START, Case, SuiteConfig, build_controller, controller_spec, square
from bipedbc.evaluation.provenance import provenance
from bipedbc.evaluation.results_table import load_document
from bipedbc.evaluation.seeds import combine_verdicts, interval, nested_interval, verdict
from bipedbc.evaluation.suite import DEFAULT_BATCH, run_cases
from bipedbc.rollout.cache import code_key, digest, read_json, write_json
from bipedbc.rollout.pool import run_jobs
from bipedbc.sim.mismatch import HARDWARE, KEYS, parse_mismatch

MEASURES = {
    "pulse_100ms_N": square(100, False),
    "pulse_500ms_N": square(500, False),
    "ramp_1s_N": f"ramp:peak=1,rise=1,hold=2,start={PUSH_START:g}",
}
"""The threshold searches of the robustness grid (unit-amplitude pushes, as the suite's)."""
JITTER = "jitter_Nm"
PULSE_MARGIN_N = 1.0
RAMP_RATIO = 1.3


def variants(keys: tuple[str, ...] | None = None) -> list[tuple[str, str]]:
    """(label, canonical mismatch spec) of the grid: nominal first, then each key low and high, then the hardware
    variant; ``keys`` limits the single mismatches to those keys (the hardware variant stays)."""
    out = [("nominal", "")]
    for k in keys if keys is not None else tuple(k for k, key in KEYS.items() if key.single):
        for v in KEYS[k].grid:
            spec = parse_mismatch(f"{k}={v}").spec()
            out.append((spec, spec))
    out.append(("hardware", parse_mismatch(HARDWARE).spec()))
    return out


def option_subset(option: str, text: str | None, known: tuple[str, ...]) -> tuple[str, ...] | None:
    """``--OPTION A,B,...`` -> the names, each one of ``known`` (None stays None); anything else is a one-line
    ConfigError."""
    if text is None:
        return None
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise ConfigError(f"--{option}: unknown {', '.join(bad) or '(empty)'}; choose from {', '.join(known)}")
    return names


def check_keys(text: str | None) -> tuple[str, ...] | None:
    """``--variants KEY,...`` -> the keys (None: all)."""
    return option_subset("variants", text, tuple(KEYS))


def check_measures(text: str | None) -> tuple[str, ...]:
    """``--measures NAME,...`` -> the measures (None: all)."""
    known = (*MEASURES, JITTER)
    return option_subset("measures", text, known) or known


def build_robustness_cases(cfg: SuiteConfig, grid: list[tuple[str, str]], measures: tuple[str, ...]) -> list[Case]:
    cases = []
    for label, spec in grid:
        for name in cfg.controllers:
            cs = controller_spec(name, cfg.model, mismatch=spec, coupling=cfg.coupling)
            for measure in measures:
                push = MEASURES[measure]
                for seed in cfg.seeds:
                    cases.append(Case("robustness", "threshold", cs, push, {"variant": label, "measure": measure},
                                      seed=seed))
    return cases


def _jitter_job(job) -> tuple[str, float]:
    key, spec, seed, sensing, path = job
    hit = read_json(Path(path))
    if hit is not None:
        return key, hit["jitter_Nm"]
    value = standing_torque_jitter(build_controller(spec, seed), seed=seed, sensing=sensing,
                                   mismatch=spec.get("mismatch"))
    write_json(Path(path), {"jitter_Nm": value})
    return key, value


def run_robustness(cfg: SuiteConfig, out: Path, keys: tuple[str, ...] | None = None, workers: int = 2,
                   batch: int = DEFAULT_BATCH, progress: bool = True, cluster: str | None = None, command: str = "",
                   measures: tuple[str, ...] = (*MEASURES, JITTER)) -> dict:
    """Run the grid (``keys``: only those mismatch keys; ``measures``: only those of MEASURES and JITTER); write
    OUT/robustness.json, OUT/robustness.md and OUT/robustness.png. Resumable: finished searches and jitter
    episodes stay on disk."""
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    grid = variants(keys)
    cases = build_robustness_cases(cfg, grid, tuple(m for m in measures if m != JITTER))
    results = run_cases(cases, cfg, out, workers, progress, batch, cluster)
    jobs, cells = [], []
    for label, spec in grid if JITTER in measures else ():
        for name in cfg.controllers:
            cs = controller_spec(name, cfg.model, mismatch=spec, coupling=cfg.coupling)
            for seed in cfg.seeds:
                key = digest("jitter", cs, seed, cfg.sensing)
                jobs.append((key, cs, seed, cfg.sensing, str(out / "jitter" / f"{key}.json")))
                cells.append((label, name, seed))
    jitter = dict(run_jobs(_jitter_job, jobs, workers))
    values: dict[tuple[str, str, str], dict[int, float | None]] = {}
    for c in cases:
        r = results[c.key]
        values.setdefault((c.meta["variant"], c.spec["name"], c.meta["measure"]), {})[c.seed] = r["contact_loss_N"]
    for job, (label, name, seed) in zip(jobs, cells, strict=True):
        values.setdefault((label, name, JITTER), {})[seed] = jitter[job[0]]
    rows = _rows(values, grid, cfg, measures)
    res = {"schema": "bipedbc.robustness/1", "command": command, "controllers": list(cfg.controllers),
           "model": cfg.model, "sensing": cfg.sensing, "evaluation_seeds": list(cfg.seeds),
           "variants": [{"label": lb, "mismatch": parse_mismatch(s).as_dict()} for lb, s in grid],
           "measures": list(measures), "rows": rows, "goals": _goals(rows, cfg),
           **provenance(), "code_key": code_key(),
           "timings": {"total_s": time.perf_counter() - t0, "cases": len(cases), "jitter_episodes": len(jobs)}}
    (out / "robustness.json").write_text(json.dumps(res, indent=2) + "\n")
    write_robustness_report(res, out / "robustness.md")
    return res


def goals_over_models(docs: list[dict]) -> list[dict]:
    """Issue 17's goals over several robustness documents, one per training seed's model, run on the same grid,
    controllers, measures and evaluation seeds (a one-line ConfigError otherwise)."""
    first = docs[0]
    for key in ("controllers", "measures", "evaluation_seeds", "sensing"):
        if any(d[key] != first[key] for d in docs[1:]):
            raise ConfigError(f"robustness files differ in {key}: {[d[key] for d in docs]}")
    labels = [[v["label"] for v in d["variants"]] for d in docs]
    if any(x != labels[0] for x in labels[1:]):
        raise ConfigError("robustness files differ in their variants: run them with the same --variants")
    return _judge([d["rows"] for d in docs], set(first["controllers"]))


def load_robustness(path: Path) -> dict:
    """A robustness.json, checked to be one (a one-line DataError otherwise)."""
    return load_document(path, "robustness", lambda d: d.get("schema") == "bipedbc.robustness/1",
                         "not a robustness file of bipedbc evaluate --robustness (schema bipedbc.robustness/1)")


def _num(x) -> float:
    """A threshold as a number: None (no failure up to the search's cap) is infinite."""
    return math.inf if x is None else float(x)


def _rows(values: dict, grid: list[tuple[str, str]], cfg: SuiteConfig, measures: tuple[str, ...]) -> list[dict]:
    rows = []
    for label, _ in grid:
        for name in cfg.controllers:
            for measure in measures:
                per = values[(label, name, measure)]
                nominal = values[("nominal", name, measure)]
                ratios = [_num(per[s]) / _num(nominal[s]) for s in cfg.seeds
                          if per.get(s) is not None and nominal.get(s) not in (None, 0.0)
                          and math.isfinite(_num(per[s])) and math.isfinite(_num(nominal[s]))]
                med = float(np.median([_num(per[s]) for s in cfg.seeds]))
                nom = float(np.median([_num(nominal[s]) for s in cfg.seeds]))
                ci = interval(ratios, np.median)
                rows.append({"variant": label, "controller": name, "measure": measure,
                             "per_seed": {str(s): per[s] for s in cfg.seeds},
                             "median": None if math.isinf(med) else med,
                             "fraction_of_nominal": (med / nom) if math.isfinite(med) and math.isfinite(nom) and nom
                             else None,
                             "fraction_ci": None if ci is None else list(ci)})
    return rows


def _cell(rows: list[dict], variant: str, controller: str, measure: str) -> dict | None:
    for r in rows:
        if (r["variant"], r["controller"], r["measure"]) == (variant, controller, measure):
            return r
    return None


GOALS = (("bc no more than 1 N below frc on the 100 ms pulse, under every mismatch", "bc", "frc", "pulse_100ms_N",
          lambda x, y: x - y, -PULSE_MARGIN_N),
         ("bc at least 1.3x frc_i on the 1 s ramp-and-hold, under every mismatch", "bc", "frc_i", "ramp_1s_N",
          lambda x, y: x / y, RAMP_RATIO))
"""Issue 17's goals: (text, controller, baseline, measure, paired quantity, bar)."""


def _goals(rows: list[dict], cfg: SuiteConfig) -> list[dict]:
    """The issue's two goals over every variant: per variant the paired per-seed difference (pulse) or ratio
    (ramp), its median and the interval of the median, combined over the variants (missed if any is missed, met if
    all are met). Several models: :func:`goals_over_models`."""
    return _judge([rows], set(cfg.controllers))


def _pairs(rows: list[dict], label: str, a: str, b: str, measure: str, fn) -> list[float]:
    ra, rb = _cell(rows, label, a, measure), _cell(rows, label, b, measure)
    pairs = [fn(_num(ra["per_seed"][s]), _num(rb["per_seed"][s])) for s in ra["per_seed"]]
    return [p for p in pairs if math.isfinite(p)]


def _judge(models: list[list[dict]], ctls: set[str]) -> list[dict]:
    """The goals from the rows of one model or several (the same grid and evaluation seeds): one model, the median
    of its per-seed pairs and a bootstrap interval of the median; several, the mean over every (training seed,
    evaluation seed) pair and a nested bootstrap interval (training seeds, then their evaluation seeds), as the
    multi-seed study judges the suite's goals."""
    goals = []
    labels = list(dict.fromkeys(r["variant"] for r in models[0]))
    for goal, a, b, measure, fn, bar in GOALS:
        if not {a, b} <= ctls or not any(r["measure"] == measure for r in models[0]):
            continue
        per_variant, verdicts, worst = [], [], None
        for label in labels:
            groups = [_pairs(rows, label, a, b, measure, fn) for rows in models]
            if len(models) == 1:
                pairs = groups[0]
                est = float(np.median(pairs)) if pairs else None
                ci = interval(pairs, np.median)
            else:
                flat = [x for g in groups for x in g]
                est = float(np.mean(flat)) if flat else None
                ci = nested_interval(groups)
            v = verdict(ci, bar)  # one seed, no interval: not shown
            verdicts.append(v)
            per_variant.append({"variant": label, "estimate": est, "ci": None if ci is None else list(ci),
                                "verdict": v})
            if est is not None and (worst is None or est < worst["estimate"]):
                worst = per_variant[-1]
        goals.append({"goal": goal, "verdict": combine_verdicts(verdicts),
                      "estimate": None if worst is None else worst["estimate"],
                      "ci": None if worst is None else worst["ci"],
                      "worst_variant": None if worst is None else worst["variant"], "per_variant": per_variant})
    return goals


def write_robustness_report(res: dict, md: Path) -> None:
    """The report ``md`` (a table per measure) and its heat map beside it (``md`` with .png), from
    robustness.json alone (``bipedbc robustness-report`` regenerates both)."""
    md.parent.mkdir(parents=True, exist_ok=True)
    png = md.with_suffix(".png")
    heatmap(res, png)
    rows, ctls = res["rows"], res["controllers"]
    labels = [v["label"] for v in res["variants"]]
    L = ["# bipedbc robustness: model mismatch", "", f"Command: `{res['command']}`  ",
         f"Controllers {', '.join(ctls)}; model `{res['model']}`; sensing **{res['sensing']}**; evaluation seeds "
         f"{res['evaluation_seeds']}; bipedbc {res['bipedbc_version']}; {res['timings']['total_s']:.0f} s.", "",
         "Each cell: the median over the evaluation seeds as a fraction of the controller's own nominal value, "
         "with the 95 % bootstrap interval of the per-seed ratios when there are two seeds or more. "
         "Thresholds: first failing amplitude (N, 1 N grid); jitter: the standing joint-torque standard deviation "
         "(N·m; above 1 is worse). The hardware variant's values are in docs/robustness.md.", "", f"![]({png.name})",
         "", "## Goals", "", "| goal | verdict | worst variant | estimate [95 % interval] |", "|---|---|---|---|"]
    for g in res["goals"]:
        ci = "" if g["ci"] is None else f" [{g['ci'][0]:.2f}, {g['ci'][1]:.2f}]"
        est = "n/a" if g["estimate"] is None else f"{g['estimate']:.2f}{ci}"
        L.append(f"| {g['goal']} | {g['verdict']} | {g['worst_variant']} | {est} |")
    for measure in res["measures"]:
        L += ["", f"## {measure}", "", "| variant | " + " | ".join(ctls) + " |", "|---|" + "---|" * len(ctls)]
        for label in labels:
            cells = []
            for c in ctls:
                r = _cell(rows, label, c, measure)
                if r is None or r["median"] is None:
                    cells.append("none" if r is not None else "")
                    continue
                frac = "" if r["fraction_of_nominal"] is None else f" ({r['fraction_of_nominal']:.2f}"
                ci = "" if r["fraction_ci"] is None else f" [{r['fraction_ci'][0]:.2f}, {r['fraction_ci'][1]:.2f}]"
                cells.append(f"{r['median']:.3g}{frac}{ci}{')' if frac else ''}")
            L.append(f"| {label} | " + " | ".join(cells) + " |")
    md.write_text("\n".join(L) + "\n")


def write_models_report(docs: list[dict], names: list[str], md: Path) -> dict:
    """The report ``md`` of several models' robustness files (one per training seed): issue 17's goals judged over
    all of them (:func:`goals_over_models`), each goal's per-variant estimate and interval, and each model's own
    verdicts; written from the files alone. Returns the goals."""
    goals = goals_over_models(docs)
    first = docs[0]
    L = ["# bipedbc robustness over training seeds", "",
         f"{len(docs)} models ({', '.join(f'`{n}`' for n in names)}), each `bipedbc evaluate --robustness` on the "
         f"same grid; controllers {', '.join(first['controllers'])}; sensing **{first['sensing']}**; evaluation seeds "
         f"{first['evaluation_seeds']}. Commands: " + "; ".join(f"`{d['command']}`" for d in docs), "",
         "Per variant the paired quantity (bc minus frc on the 100 ms pulse, N; bc over frc_i on the 1 s "
         "ramp-and-hold) over every training seed x evaluation seed, its mean and a 95 % interval from a nested "
         "bootstrap (training seeds, then their evaluation seeds). **met**: every variant's interval clears the "
         "bar; **missed**: one falls short; *not shown*: otherwise.", "",
         "| goal | verdict | worst variant | estimate [95 % interval] | per model |", "|---|---|---|---|---|"]
    for g in goals:
        ci = "" if g["ci"] is None else f" [{g['ci'][0]:.3g}, {g['ci'][1]:.3g}]"
        est = "n/a" if g["estimate"] is None else f"{g['estimate']:.3g}{ci}"
        own = ", ".join(next((x["verdict"] for x in d["goals"] if x["goal"] == g["goal"]), "n/a") for d in docs)
        L.append(f"| {g['goal']} | {g['verdict']} | {g['worst_variant']} | {est} | {own} |")
    for g in goals:
        L += ["", f"## {g['goal']}", "", "| variant | estimate [95 % interval] | verdict |", "|---|---|---|"]
        for v in g["per_variant"]:
            ci = "" if v["ci"] is None else f" [{v['ci'][0]:.3g}, {v['ci'][1]:.3g}]"
            est = "n/a" if v["estimate"] is None else f"{v['estimate']:.3g}{ci}"
            L.append(f"| {v['variant']} | {est} | {v['verdict']} |")
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text("\n".join(L) + "\n")
    return goals


def heatmap(res: dict, path: Path) -> None:
    """One figure: rows the variants, columns each controller's measures, colour the fraction of its nominal value
    (for jitter the inverse, so that red is worse everywhere), the number written in each cell."""
    from bipedbc.viz.figures import plt  # matplotlib: figures only

    labels = [v["label"] for v in res["variants"]]
    cols = [(c, m) for c in res["controllers"] for m in res["measures"]]
    grid = np.full((len(labels), len(cols)), np.nan)
    for i, label in enumerate(labels):
        for j, (c, m) in enumerate(cols):
            r = _cell(res["rows"], label, c, m)
            f = None if r is None else r["fraction_of_nominal"]
            if f is not None:
                grid[i, j] = f
    shown = np.where(np.array([m == JITTER for _, m in cols])[None, :], 1.0 / grid, grid)
    fig, ax = plt.subplots(figsize=(max(5.0, 2.5 + 0.55 * len(cols)), 1.6 + 0.28 * len(labels)))
    im = ax.imshow(shown, cmap="RdYlGn", vmin=0.5, vmax=1.5, aspect="auto")
    for i in range(len(labels)):
        for j in range(len(cols)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=6)
    ax.set_yticks(range(len(labels)), labels, fontsize=7)
    ax.set_xticks(range(len(cols)), [f"{c}\n{m.rsplit('_', 1)[0]}" for c, m in cols],
                  fontsize=6, rotation=90)
    fig.colorbar(im, ax=ax, label="fraction of nominal (jitter: inverse)")
    ax.set_title("Fraction of each controller's nominal value", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
