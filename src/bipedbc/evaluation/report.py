"""``report.md`` and the figures of an evaluation (laid out like the paper's figure 13, table 4, figures
14-15, plus our ramp and front figures), from its ``results.json`` document."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bipedbc.evaluation.front import PER_SEED_KEYS, seed_values
from bipedbc.evaluation.goals import find_row, jerk_per_seed
from bipedbc.evaluation.results_table import GOALS_HEADER, estimate_cell, goals_note, verdict_cell
from bipedbc.evaluation.seeds import nested_interval
from bipedbc.evaluation.study_table import in_table_order
from bipedbc.viz.figures import plt


def _fmt(v, nd=0, unit=""):
    if v is None:
        return "—"
    return f"{v:.{nd}f}{unit}"


def write_report(res: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(res, indent=2) + "\n")
    figs = make_figures(res, out)
    ctls = list(dict.fromkeys([r["controller"] for r in res["pulses"] + res["ramps"] + res["jerk"]
                                + res.get("points", [])]))
    L = ["# bipedbc evaluation", "",
         f"Command: `{res['command']}`  ", f"Seed {res['seed']}, sensing **{res['sensing']}**"
         + (" (noise, bias, quantisation, 1-tick latency)" if res["sensing"] == "realistic"
            else " (no noise, no latency)")
         + f"; model `{res.get('model')}` (id {res.get('model_id')}); bipedbc {res['bipedbc_version']}.  ",
         f"Wall time {res['timings']['total_s']:.0f} s on {res['workers']} workers "
         f"({res['timings']['cases']} cases, {res['timings']['episodes_on_disk']} episodes on disk).", ""]
    L += ["## Goals", "", goals_note(res), "", *GOALS_HEADER]
    for g in res["goals"]:
        point = "yes" if g["met"] else ("no" if g["met"] is False else "n/a")
        L.append(f"| {g['goal']} | {verdict_cell(g)} | {estimate_cell(g)} | {point} | {g['detail']} |")
    if res["pulses"]:
        L += ["", "## 1. Resistance to balance loss (figure 13)", "",
              "First amplitude (1 N grid) with loss of foot contact or a fall, and with foot slip, as N "
              "(fraction of the reference limit). Series: "
              f"{res['config']['series_count']} pulses, 400 ms between the end of one and the start of the next.", "",
              "| push | limit | " + " | ".join(f"{c} contact / slip" for c in ctls) + " |",
              "|---|---|" + "---|" * len(ctls)]
        keys = list(dict.fromkeys((r["width_ms"], r["series"]) for r in res["pulses"]))
        for w, s in keys:
            cells = []
            lim = None
            for c in ctls:
                r = find_row(res["pulses"], controller=c, width_ms=w, series=s)
                if r is None:
                    cells.append("")
                    continue
                lim = r["reference_limit_N"]
                cells.append(f"{_fmt(r['contact_loss_N'])} ({_fmt(r['contact_loss_fraction'], 2)}) / "
                             f"{_fmt(r['foot_slip_N'])}")
            L.append(f"| {w} ms {'series' if s else 'single'} | {lim:.1f} N | " + " | ".join(cells) + " |")
        L += ["", f"![figure 13]({figs['pulses']})"]
    if res["jerk"]:
        amps = sorted({r["amplitude_N"] for r in res["jerk"]})
        L += ["", "## 2. Jerk of the balancing motion (table 4)", "",
              "One 100 ms pulse at the CoM; CoM and trunk accelerations low-passed at 10 Hz, jerk by numerical "
              "differentiation, summed from the push start over 2 s (eq. 6-7). 'loss' where the robot lost "
              "contact or fell.", "",
              "| amplitude | " + " | ".join(f"{c} J_L | {c} J_A" for c in ctls) + " |",
              "|---|" + "---|---|" * len(ctls)]
        for a in amps:
            cells = []
            for c in ctls:
                r = find_row(res["jerk"], controller=c, amplitude_N=a)
                cells += (["loss", "loss"] if r is None or r["lost"] else [f"{r['J_L']:.3g}", f"{r['J_A']:.3g}"])
            L.append(f"| {a:g} N | " + " | ".join(cells) + " |")
    if res["ramps"]:
        L += ["", "## 3. Sustained forces: ramp-and-hold", "",
              "Peak (1 N grid) at which a foot loses contact or the robot falls; fraction of the reference limit / "
              "of the static bound with lean.", "",
              "| rise | limit | static (lean) | " + " | ".join(ctls) + " |", "|---|---|---|" + "---|" * len(ctls)]
        for rise in sorted({r["rise_s"] for r in res["ramps"]}):
            cells = []
            lim = st = None
            for c in ctls:
                r = find_row(res["ramps"], controller=c, rise_s=rise)
                if r is None:
                    cells.append("")
                    continue
                lim, st = r["reference_limit_N"], r["static_lean_N"]
                cells.append(f"{_fmt(r['contact_loss_N'])} ({_fmt(r['contact_loss_fraction'], 2)} / "
                             f"{_fmt(r['contact_loss_static_lean_fraction'], 2)})")
            L.append(f"| {rise:g} s | {lim:.1f} N | {st:.1f} N | " + " | ".join(cells) + " |")
        L += ["", f"![ramps]({figs['ramps']})"]
    if res.get("points"):
        L += points_section(res, ctls, figs)
    fr = res["front"]
    if fr["points"]:
        L += ["", "## 4. Resistance against smoothness", "",
              f"Each FRC family member (best gain vectors of `bipedbc tune-frc`) is a point: its 100 ms contact-loss "
              f"threshold and its J_A on a {fr['amplitude_N']} N, 100 ms pulse. Front members: "
              f"{', '.join(fr['family_front'])}. On or beyond the front: "
              + ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in fr["on_or_beyond_front"].items()) + ".", "",
              f"![front]({figs['front']})"]
    imp = res["impulse"]
    if imp["per_controller"]:
        L += ["", "## 5. Impulse threshold against irregular pushes (figures 14-15)", "",
              "Hand-like irregular pushes at random trunk points; impulse raised on a 0.1 N·s grid until loss of "
              "foot contact; the minimum over each set's cases is the set's threshold.", "",
              "| controller | mean (N·s) | std (N·s) | sets |", "|---|---|---|---|"]
        for c, v in imp["per_controller"].items():
            L.append(f"| {c} | {v['mean_Ns']:.2f} | {v['std_Ns']:.2f} | {len(v['set_thresholds_Ns'])} |")
        L += ["", "Welch's t-test: " + "; ".join(
            f"{t['a']} vs {t['b']}: t = {_fmt(t['t'], 2)}, p = {_fmt(t['p'], 4)}" for t in imp["welch"]) + ".",
              "", f"![figure 14]({figs['impulse']})", "", f"![figure 15]({figs['impulse_jerk']})"]
    L += ["", "Schema of results.json: docs/evaluation.md."]
    (out / "report.md").write_text("\n".join(L) + "\n")


COLORS = {"frc": "tab:blue", "frc_i": "tab:cyan", "bc": "tab:red", "teleop": "tab:green"}


def _grouped_bars(ax, groups: list, labels: list[str], value, tick_labels: list[str], limits=None) -> None:
    """One bar per label in each group (``value(label, group)``; None draws nothing), optionally a
    reference-limit mark per group."""
    x = np.arange(len(groups))
    bw = 0.8 / max(len(labels), 1)
    for i, c in enumerate(labels):
        ax.bar(x + (i - (len(labels) - 1) / 2) * bw, [value(c, g) or 0 for g in groups], bw, label=c,
               color=COLORS.get(c))
    if limits is not None:
        ax.scatter(x, limits, marker="_", s=600, color="k", label="reference limit", zorder=3)
    ax.set_xticks(x, tick_labels)


def _seed_points(ax, groups: list, labels: list[str], row, tick_labels: list[str]) -> None:
    """Thresholds as fractions of the reference limit on a linear axis from 0: every seed a point, the row's
    central value (an evaluation's median, a study's mean) a bar-like tick, its 95 % interval a whisker
    (``row(label, group)``: the results row or None)."""
    x = np.arange(len(groups))
    bw = 0.8 / max(len(labels), 1)
    for i, c in enumerate(labels):
        xs = x + (i - (len(labels) - 1) / 2) * bw
        for xi, g in zip(xs, groups, strict=True):
            r = row(c, g)
            if r is None or r.get("contact_loss_N") is None:
                continue
            lim = r["reference_limit_N"]
            per = [v for v in r.get("contact_loss_per_seed_N", [r["contact_loss_N"]]) if v is not None]
            ax.scatter(np.full(len(per), xi) + np.linspace(-0.25, 0.25, len(per)) * bw, np.array(per) / lim, s=10,
                       color=COLORS.get(c), alpha=0.6, zorder=2)
            ax.scatter([xi], [r["contact_loss_N"] / lim], marker="_", s=200, color=COLORS.get(c), zorder=3,
                       label=c if g == groups[0] else None)
            ci = r.get("contact_loss_ci95_N")
            if ci:
                ax.plot([xi, xi], [ci[0] / lim, ci[1] / lim], color=COLORS.get(c), lw=1.5, zorder=3)
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="reference limit")
    ax.set_ylim(0, max(1.15, ax.get_ylim()[1]))
    ax.set_xticks(x, tick_labels)


def point_label(point) -> str:
    """A push point as the tables and figures name it (trunk frame X:Z, or the CoM)."""
    return "CoM" if point is None else f"{point[0]:g}:{point[1]:g}"


def points_section(res: dict, ctls: list[str], figs: dict) -> list[str]:
    """The ``points`` part: per push shape, each point's threshold per controller (median [95 % interval],
    fraction of that point's reference limit) and, for the ramps, the CoM's sway over the last second of the hold
    at the largest amplitude survived."""
    rows = res["points"]
    L = ["", "## Pushes away from the CoM", "",
         "Pulses and ramp-and-hold forces applied at points of the trunk (trunk frame X:Z, m; the reference limit "
         "divides by 1 + dz/h for a point dz above the CoM, docs/model.md). Cell: first failing amplitude (N) "
         "[95 % interval] (fraction of the point's limit); ramps also: the CoM's peak-to-peak sway (mm) over the "
         "last second of the hold at the largest amplitude survived.", ""]
    points = list(dict.fromkeys(json_point(r["point"]) for r in rows))
    for shape in dict.fromkeys(r["shape"] for r in rows):
        L += [f"### {shape}", "", "| point | limit | " + " | ".join(ctls) + " |", "|---|---|" + "---|" * len(ctls)]
        for pt in points:
            cells, lim = [], None
            for c in ctls:
                r = next((x for x in rows if x["controller"] == c and x["shape"] == shape
                          and json_point(x["point"]) == pt), None)
                if r is None:
                    cells.append("")
                    continue
                lim = r["reference_limit_N"]
                ci = r.get("contact_loss_ci95_N")
                cell = f"{_fmt(r['contact_loss_N'])}" + (f" [{ci[0]:g}, {ci[1]:g}]" if ci else "") + \
                    f" ({_fmt(r['contact_loss_fraction'], 2)})"
                if r.get("hold_sway_m") is not None:
                    cell += f", sway {1000 * r['hold_sway_m']:.1f} mm"
                cells.append(cell)
            L.append(f"| {point_label(pt)} | {_fmt(lim, 1)} N | " + " | ".join(cells) + " |")
        L.append("")
    L += [f"![points]({figs['points']})"]
    return L


def json_point(point):
    """A row's point as a hashable value (JSON gives lists)."""
    return None if point is None else tuple(point)


def _save(fig, out: Path, name: str) -> str:

    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


STUDY_FIGURE = "study_thresholds.png"


def study_figure(thresholds: list[dict], out: Path, name: str = STUDY_FIGURE) -> str | None:
    """A multi-seed study's thresholds (``study_table.thresholds_over_models``) as fractions of each push's
    reference limit: every (training seed, evaluation seed) pair a point, the mean a tick, the nested-bootstrap
    interval a whisker. The pushes without a limit in newtons (the irregular pushes) are left out."""
    rows = [t for t in thresholds if t["reference_limit"]]
    if not rows:
        return None
    ctls = in_table_order(c for t in rows for c in t["controllers"])

    def row(c: str, t: dict) -> dict | None:
        x = t["controllers"].get(c)
        if x is None or x["mean"] is None:
            return None
        return {"reference_limit_N": t["reference_limit"], "contact_loss_N": x["mean"], "contact_loss_ci95_N":
                x["ci95"], "contact_loss_per_seed_N": [v for g in x["per_evaluation_seed"].values() for v in g]}

    fig, ax = plt.subplots(figsize=(1.8 * len(rows) + 3, 4))
    _seed_points(ax, rows, ctls, row, [t["push"].replace(" + ", "\n+ ") for t in rows])
    ax.set_ylabel("first failing amplitude / reference limit")
    ax.set_title("every training x evaluation seed a point; mean and 95 % interval (nested bootstrap)", fontsize=9)
    ax.tick_params(axis="x", labelsize=8)
    ax.legend(fontsize=8)
    return _save(fig, out, name)


STUDY_JERK_FRONT_FIGURE = "study_jerk_front.png"


def study_jerk_front_figure(results: list[dict], out: Path, name: str = STUDY_JERK_FRONT_FIGURE) -> str | None:
    """A study's jerk and front over its models (one evaluation ``results.json`` each, the same evaluation seeds):
    left, J_A at every jerk amplitude, every (training seed, evaluation seed) a point, the mean a tick and the
    nested-bootstrap interval a whisker, on a linear axis from 0 (lost episodes left out); right, the front: the
    FRC family's members and frc (each evaluation seed's point, faint, and the medians), and bc on every training x
    evaluation seed, as the 100 ms threshold's fraction of its limit against J_A at the common amplitude."""
    if not results or not results[0]["jerk"]:
        return None
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.5))
    amps = sorted({r["amplitude_N"] for r in results[0]["jerk"]})
    ctls = in_table_order(r["controller"] for r in results[0]["jerk"])
    bw = 0.8 / max(len(ctls), 1)
    for i, c in enumerate(ctls):
        for k, a in enumerate(amps):
            rows = [find_row(res["jerk"], controller=c, amplitude_N=a) for res in results]
            groups = [[v for v in jerk_per_seed(r, "J_A").values() if v is not None] for r in rows if r]
            groups = groups[:1] if c != "bc" else groups  # a baseline's cases are the same for every model
            flat = [v for g in groups for v in g]
            if not flat:
                continue
            xi = k + (i - (len(ctls) - 1) / 2) * bw
            ax.scatter(np.full(len(flat), xi) + np.linspace(-0.25, 0.25, len(flat)) * bw, flat, s=8, alpha=0.5,
                       color=COLORS.get(c), label=c if k == 0 else None)
            ax.scatter([xi], [np.mean(flat)], marker="_", s=200, color=COLORS.get(c), zorder=3)
            ci = nested_interval(groups)
            if ci:
                ax.plot([xi, xi], list(ci), color=COLORS.get(c), lw=1.5, zorder=3)
    ax.set_xticks(np.arange(len(amps)), [f"{a:g} N" for a in amps])
    ax.set_ylim(0, None)
    ax.set_xlabel("100 ms pulse amplitude")
    ax.set_ylabel("J_A ((rad/s^3)^2)")
    ax.legend(fontsize=8)
    fr = results[0]["front"]
    pts = {p["label"]: p for p in fr["points"]}
    lim = next((r["reference_limit_N"] for r in results[0]["pulses"] if r["width_ms"] == 100 and not r["series"]),
               None)
    def seed_points(p: dict) -> list[tuple[float, float]]:  # (threshold / limit, J_A) of each seed with both
        if not all(k in p for k in PER_SEED_KEYS):
            return []
        return [(a / lim, b) for a, b in zip(*seed_values(p), strict=True) if a is not None and b is not None]

    if lim:
        for label, p in pts.items():
            if label == "bc" or p.get("J_A") is None or p.get("contact_loss_N") is None:
                continue
            color = "0.6" if p["family"] else COLORS.get(label)
            faint = seed_points(p)
            if faint:
                bx.scatter(*zip(*faint, strict=True), s=8, alpha=0.3, color=color)
            bx.scatter([p["contact_loss_N"] / lim], [p["J_A"]], s=40, color=color,
                       label="frc family" if p["family"] and label == fr["family_front"][0] else
                       (None if p["family"] else label), zorder=3)
        def bc_points(p: dict) -> list[tuple[float, float]]:  # a document without per-seed values: its medians
            if all(k in p for k in PER_SEED_KEYS) or p.get("contact_loss_N") is None or p.get("J_A") is None:
                return seed_points(p)
            return [(p["contact_loss_N"] / lim, p["J_A"])]

        bc = [xy for res in results for p in res["front"]["points"] if p["label"] == "bc" for xy in bc_points(p)]
        if bc:
            bx.scatter(*zip(*bc, strict=True), s=12, alpha=0.6, color=COLORS["bc"],
                       label="bc (every training x evaluation seed)", zorder=4)
        bx.set_xlim(0, 1.15)
        bx.set_ylim(0, None)
        bx.axvline(1.0, color="k", lw=0.8, ls="--")
        bx.set_xlabel("100 ms pulse: first failing amplitude / reference limit")
        bx.set_ylabel(f"J_A at {fr['amplitude_N']:g} N")
        bx.legend(fontsize=7)
    return _save(fig, out, name)


def make_figures(res: dict, out: Path) -> dict:

    figs = {}
    ctls = list(dict.fromkeys([r["controller"] for r in res["pulses"] + res["ramps"] + res["jerk"]
                                + res.get("points", [])]))
    if res["pulses"]:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=False)
        for ax, series in zip(axes, (False, True), strict=True):
            widths = sorted({r["width_ms"] for r in res["pulses"] if r["series"] == series})
            _seed_points(ax, widths, ctls,
                         lambda c, w, series=series: find_row(res["pulses"], controller=c, width_ms=w, series=series),
                         [f"{w} ms" for w in widths])
            ax.set_ylabel("first failing amplitude / reference limit")
            ax.set_title("series of pulses" if series else "single pulse")
        axes[0].legend(fontsize=8)
        figs["pulses"] = _save(fig, out, "fig13_pulses.png")
    if res["ramps"]:
        fig, ax = plt.subplots(figsize=(6, 4))
        rises = sorted({r["rise_s"] for r in res["ramps"]})
        _seed_points(ax, rises, ctls, lambda c, r: find_row(res["ramps"], controller=c, rise_s=r),
                     [f"rise {r:g} s" for r in rises])
        ax.set_ylabel("first failing peak / reference limit")
        ax.legend(fontsize=8)
        figs["ramps"] = _save(fig, out, "ramps.png")
    if res.get("points"):
        shapes = list(dict.fromkeys(r["shape"] for r in res["points"]))
        points = list(dict.fromkeys(json_point(r["point"]) for r in res["points"]))
        fig, axes = plt.subplots(1, len(shapes), figsize=(4.5 * len(shapes), 4), squeeze=False)
        for ax, shape in zip(axes[0], shapes, strict=True):
            _seed_points(ax, points, ctls, lambda c, pt, shape=shape: next(
                (r for r in res["points"] if r["controller"] == c and r["shape"] == shape
                 and json_point(r["point"]) == pt), None), [point_label(pt) for pt in points])
            ax.set_title(shape)
            ax.set_xlabel("push point (trunk frame X:Z, m)")
            ax.tick_params(axis="x", labelsize=7)
        axes[0][0].set_ylabel("first failing amplitude / the point's reference limit")
        axes[0][0].legend(fontsize=7)
        figs["points"] = _save(fig, out, "points.png")
    fr = res["front"]
    if fr["points"]:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        fam = [p for p in fr["points"] if p["family"] and p.get("J_A") and p.get("contact_loss_N")]
        ax.scatter([p["contact_loss_N"] for p in fam], [p["J_A"] for p in fam], color="0.6", label="frc family")
        front = sorted([p for p in fam if p["label"] in fr["family_front"]], key=lambda p: p["contact_loss_N"])
        ax.plot([p["contact_loss_N"] for p in front], [p["J_A"] for p in front], color="0.3", label="family front")
        for p in fr["points"]:
            if not p["family"] and p.get("J_A") and p.get("contact_loss_N"):
                ax.scatter([p["contact_loss_N"]], [p["J_A"]], color=COLORS.get(p["label"]), s=60, label=p["label"],
                           zorder=3)
        ax.set_yscale("log")
        ax.set_xlabel("100 ms pulse: first amplitude with loss of contact (N)")
        ax.set_ylabel(f"J_A at {fr['amplitude_N']} N ((rad/s^3)^2)")
        ax.legend(fontsize=8)
        figs["front"] = _save(fig, out, "front.png")
    imp = res["impulse"]
    if imp["per_controller"]:
        fig, ax = plt.subplots(figsize=(5, 4))
        labels = list(imp["per_controller"])
        ax.bar(labels, [imp["per_controller"][c]["mean_Ns"] for c in labels],
               yerr=[imp["per_controller"][c]["std_Ns"] for c in labels], capsize=6,
               color=[COLORS.get(c, "0.5") for c in labels])
        ax.set_ylabel("impulse threshold (N·s), mean ± std over sets")
        figs["impulse"] = _save(fig, out, "fig14_impulse.png")
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        ranges = sorted({tuple(r["range_Ns"]) for r in imp["jerk_by_range"]})
        for ax, key in zip(axes, ("J_L_mean", "J_A_mean"), strict=True):
            _grouped_bars(ax, ranges, labels,
                          lambda c, rg, key=key: next((r[key] for r in imp["jerk_by_range"] if r["controller"] == c
                                                       and tuple(r["range_Ns"]) == rg), None),
                          [f"{a:g}-{b:g}" for a, b in ranges])
            ax.set_xlabel("impulse range (N·s)")
            ax.set_yscale("log")
            ax.set_ylabel(key.replace("_mean", "") + " (mean of survived pushes)")
        axes[0].legend(fontsize=8)
        figs["impulse_jerk"] = _save(fig, out, "fig15_impulse_jerk.png")
    return figs
