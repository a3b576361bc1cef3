"""From the evaluation cases to ``results.json``, ``report.md`` and the figures (laid out like the
paper's figure 13, table 4, figures 14-15, plus our ramp and front figures). Also checks the goals of
the behaviour-cloning issue against the numbers, and says plainly which are missed."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from bipedbc.evaluation.suite import IMPULSE_BINS, Case

SCHEMA = "bipedbc.evaluate/1"
UNITS = {"amplitude": "N", "impulse": "N·s", "J_L": "(m/s^3)^2 summed over 1.8 ms samples",
         "J_A": "(rad/s^3)^2 summed over 1.8 ms samples", "fraction": "1 (of the reference limit)",
         "time": "s", "width_ms": "ms"}


def _survived(first):
    return None if first is None else first - 1


def assemble(cases: list[Case], results: dict[str, dict], cfg, meta: dict) -> dict:
    out: dict = {"schema": SCHEMA, **meta, "units": UNITS}
    by_part: dict[str, list[tuple[Case, dict]]] = {}
    for c in cases:
        if c.key in results:
            by_part.setdefault(c.part, []).append((c, results[c.key]))
    out["pulses"] = [{"controller": c.spec["label"], "width_ms": c.meta["width_ms"], "series": c.meta["series"],
                      "push": c.push, **{k: r[k] for k in ("reference_limit_N", "contact_loss_N", "foot_slip_N",
                                                           "contact_loss_fraction", "foot_slip_fraction",
                                                           "bc_fallbacks", "episodes")},
                      "bc_fallbacks_survived": r.get("bc_fallbacks_survived")}
                     for c, r in by_part.get("pulses", [])]
    out["jerk"] = [{"controller": c.spec["label"], "amplitude_N": r["amplitude_N"], "lost": r["lost"],
                    "J_L": r["J_L"], "J_A": r["J_A"]} for c, r in by_part.get("jerk", [])]
    out["ramps"] = [{"controller": c.spec["label"], "rise_s": c.meta["rise_s"], "hold_s": cfg.ramp_hold_s,
                     "push": c.push, **{k: r[k] for k in ("reference_limit_N", "static_lean_N", "contact_loss_N",
                                                          "foot_slip_N", "contact_loss_fraction",
                                                          "contact_loss_static_lean_fraction", "bc_fallbacks")},
                     "bc_fallbacks_survived": r.get("bc_fallbacks_survived")}
                    for c, r in by_part.get("ramps", [])]
    out["front"] = _front(by_part.get("front", []))
    out["impulse"] = _impulse(by_part.get("impulse", []))
    out["goals"] = goals(out)
    return out


def _front(items) -> dict:
    pts: dict[str, dict] = {}
    amp = None
    for c, r in items:
        p = pts.setdefault(c.spec["label"], {"label": c.spec["label"], "family": c.spec["name"] == "frc_gains"})
        if c.kind == "threshold":
            p["contact_loss_N"] = r["contact_loss_N"]
        else:
            p["J_A"], p["J_L"], p["lost_at_common_amplitude"] = r["J_A"], r["J_L"], r["lost"]
            amp = r["amplitude_N"]
    points = [p for p in pts.values() if p.get("contact_loss_N") is not None and p.get("J_A") is not None]

    def dominates(a, b):
        return (a["contact_loss_N"] >= b["contact_loss_N"] and a["J_A"] <= b["J_A"]
                and (a["contact_loss_N"] > b["contact_loss_N"] or a["J_A"] < b["J_A"]))

    family = [p for p in points if p["family"]]
    front = [p["label"] for p in family if not any(dominates(q, p) for q in family)]
    beyond = {p["label"]: not any(dominates(q, p) for q in family) for p in points if not p["family"]}
    return {"amplitude_N": amp, "points": list(pts.values()), "family_front": front,
            "on_or_beyond_front": beyond}


def welch(a: list[float], b: list[float]) -> dict:
    """Welch's unequal-variance t-test (two-sided)."""
    from scipy import stats

    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return {"t": None, "p": None, "note": "needs at least two sets per controller"}
    if np.var(a) == 0 and np.var(b) == 0:
        return {"t": None, "p": None if a.mean() == b.mean() else 0.0, "note": "zero variance"}
    t, p = stats.ttest_ind(a, b, equal_var=False)
    return {"t": float(t), "p": float(p)}


def _impulse(items) -> dict:
    per_case = []
    sets: dict[str, dict[int, list[float]]] = {}
    samples: dict[str, list[dict]] = {}
    for c, r in items:
        label = c.spec["label"]
        per_case.append({"controller": label, "set": c.meta["set"], "case": c.meta["case"], "push": c.push,
                         "sign": c.meta["sign"], "reference_limit_Ns": r["reference_limit_Ns"],
                         "contact_loss_Ns": r["contact_loss_Ns"], "contact_loss_fraction": r["contact_loss_fraction"]})
        v = r["contact_loss_Ns"] if r["contact_loss_Ns"] is not None else math.inf
        sets.setdefault(label, {}).setdefault(c.meta["set"], []).append(v)
        samples.setdefault(label, []).extend(r["jerk_samples"])
    per_ctl = {}
    for label, s in sets.items():
        th = [min(v) for _, v in sorted(s.items())]
        per_ctl[label] = {"set_thresholds_Ns": th, "mean_Ns": float(np.mean(th)),
                          "std_Ns": float(np.std(th, ddof=1)) if len(th) > 1 else 0.0}
    labels = sorted(per_ctl)
    tests = [{"a": a, "b": b, **welch(per_ctl[a]["set_thresholds_Ns"], per_ctl[b]["set_thresholds_Ns"])}
             for i, a in enumerate(labels) for b in labels[i + 1:]]
    jerk = []
    for label, smp in samples.items():
        for lo, hi in zip(IMPULSE_BINS[:-1], IMPULSE_BINS[1:], strict=True):
            sel = [x for x in smp if lo <= x["impulse_Ns"] < hi]
            if sel:
                jerk.append({"controller": label, "range_Ns": [lo, hi], "n": len(sel),
                             "J_L_mean": float(np.mean([x["J_L"] for x in sel])),
                             "J_A_mean": float(np.mean([x["J_A"] for x in sel]))})
    return {"per_case": per_case, "per_controller": per_ctl, "welch": tests, "jerk_by_range": jerk}


# ---------------------------------------------------------------- goals

def _row(rows, **kw):
    for r in rows:
        if all(r.get(k) == v for k, v in kw.items()):
            return r
    return None


def goals(res: dict) -> list[dict]:
    ctls = {r["controller"] for r in res["pulses"]} | {r["controller"] for r in res["ramps"]}
    out = []
    if not {"bc", "frc"} <= ctls:
        return [{"goal": "goals compare bc with frc, frc_i and teleop", "met": None,
                 "detail": "not all of these controllers were evaluated"}]
    # 0. a healthy model never needs the FRC fallback (else "bc" results are partly FRC's)
    rows = [r for r in res["pulses"] + res["ramps"] if r["controller"] == "bc"]
    fb = sum(int(r.get("bc_fallbacks") or 0) for r in rows)
    survived = [r.get("bc_fallbacks_survived") for r in rows]
    where = "" if fb == 0 or None in survived else \
        f" ({sum(survived)} of them in episodes the robot survived, {fb - sum(survived)} in episodes it lost)"
    out.append({"goal": "bc never falls back to FRC (guard: non-finite or out-of-range prediction)", "met": fb == 0,
                "detail": f"{fb} fallback ticks over the pulse and ramp searches{where}"})
    # 1. pulses
    worst, lines = None, []
    for r in res["pulses"]:
        if r["controller"] != "bc":
            continue
        f = _row(res["pulses"], controller="frc", width_ms=r["width_ms"], series=r["series"])
        if f and r["contact_loss_N"] is not None and f["contact_loss_N"] is not None:
            d = r["contact_loss_N"] - f["contact_loss_N"]
            worst = d if worst is None else min(worst, d)
            lines.append(f"{r['width_ms']} ms{' series' if r['series'] else ''}: bc {r['contact_loss_N']} N "
                         f"({r['contact_loss_fraction']:.2f}), frc {f['contact_loss_N']} N "
                         f"({f['contact_loss_fraction']:.2f})")
    out.append({"goal": "bc resists no less than frc (within 1 N) at every square-pulse width, single and series",
                "met": None if worst is None else worst >= -1, "detail": "; ".join(lines)})
    # 2. ramps vs frc_i
    lines, ok = [], []
    for r in res["ramps"]:
        if r["controller"] != "bc" or r["rise_s"] not in (1.0, 2.0):
            continue
        f = _row(res["ramps"], controller="frc_i", rise_s=r["rise_s"])
        if f and r["contact_loss_N"] and f["contact_loss_N"]:
            ratio = _survived(r["contact_loss_N"]) / max(_survived(f["contact_loss_N"]), 1)
            ok.append(ratio >= 1.3)
            lines.append(f"{r['rise_s']:g} s rise: bc holds {_survived(r['contact_loss_N'])} N, frc_i "
                         f"{_survived(f['contact_loss_N'])} N ({ratio:.2f}x)")
    out.append({"goal": "bc holds at least 1.3x frc_i's peak on 1 and 2 s ramp-and-hold forces",
                "met": all(ok) if ok else None, "detail": "; ".join(lines)})
    # 3. jerk
    lines, ok_a, ok_l = [], [], []
    for r in res["jerk"]:
        if r["controller"] != "bc" or r["lost"]:
            continue
        f = _row(res["jerk"], controller="frc", amplitude_N=r["amplitude_N"])
        if f and not f["lost"]:
            ok_a.append(r["J_A"] < f["J_A"])
            ok_l.append(r["J_L"] <= 1.2 * f["J_L"])
            lines.append(f"{r['amplitude_N']:g} N: J_A bc/frc {r['J_A'] / max(f['J_A'], 1e-12):.2f}, "
                         f"J_L bc/frc {r['J_L'] / max(f['J_L'], 1e-12):.2f}")
    beyond = res["front"]["on_or_beyond_front"].get("bc")
    out.append({"goal": "bc's angular jerk below frc's at every amplitude both survive; linear jerk <= 1.2x frc's",
                "met": (all(ok_a) and all(ok_l)) if ok_a else None, "detail": "; ".join(lines)})
    out.append({"goal": "bc on or beyond the frc family's resistance-smoothness front", "met": beyond,
                "detail": f"front of {len(res['front']['family_front'])} family members at "
                          f"{res['front']['amplitude_N']} N"})
    # 4. impulse
    imp = res["impulse"]["per_controller"]
    if "bc" in imp and "frc" in imp:
        t = next((x for x in res["impulse"]["welch"] if {x["a"], x["b"]} == {"bc", "frc"}), {})
        out.append({"goal": "bc's impulse threshold against irregular pushes at least frc's",
                    "met": imp["bc"]["mean_Ns"] >= imp["frc"]["mean_Ns"],
                    "detail": f"bc {imp['bc']['mean_Ns']:.2f} ± {imp['bc']['std_Ns']:.2f} N·s, frc "
                              f"{imp['frc']['mean_Ns']:.2f} ± {imp['frc']['std_Ns']:.2f} N·s, Welch p = "
                              f"{t.get('p') if t.get('p') is None else round(t['p'], 4)}"})
    # 5. teacher retention
    if "teleop" in ctls:
        lines, ok = [], []
        for part in ("pulses", "ramps"):
            for r in res[part]:
                if r["controller"] != "bc" or r["contact_loss_N"] is None:
                    continue
                key = ({"width_ms": r["width_ms"], "series": r["series"]} if part == "pulses"
                       else {"rise_s": r["rise_s"]})
                t = _row(res[part], controller="teleop", **key)
                if t and t["contact_loss_N"]:
                    ratio = _survived(r["contact_loss_N"]) / max(_survived(t["contact_loss_N"]), 1)
                    ok.append(ratio >= 0.9)
                    if ratio < 0.9:
                        lines.append(f"{part} {key}: {ratio:.2f}")
        if "bc" in imp and "teleop" in imp:
            ratio = imp["bc"]["mean_Ns"] / max(imp["teleop"]["mean_Ns"], 1e-9)
            ok.append(ratio >= 0.9)
            if ratio < 0.9:
                lines.append(f"impulse: {ratio:.2f}")
        out.append({"goal": "bc keeps at least 90 % of teleop's resistance on every push type",
                    "met": all(ok) if ok else None,
                    "detail": "all cases >= 0.9" if not lines else "below 0.9: " + "; ".join(lines)})
    return out


# ---------------------------------------------------------------- report

def _fmt(v, nd=0, unit=""):
    if v is None:
        return "—"
    return f"{v:.{nd}f}{unit}"


def write_report(res: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(res, indent=2) + "\n")
    figs = make_figures(res, out)
    ctls = list(dict.fromkeys([r["controller"] for r in res["pulses"] + res["ramps"] + res["jerk"]]))
    L = ["# bipedbc evaluation", "",
         f"Command: `{res['command']}`  ", f"Seed {res['seed']}, sensing **{res['sensing']}**"
         + (" (noise, bias, quantisation, 1-tick latency)" if res["sensing"] == "realistic"
            else " (no noise, no latency)")
         + f"; model `{res.get('model')}` (id {res.get('model_id')}); bipedbc {res['bipedbc_version']}.  ",
         f"Wall time {res['timings']['total_s']:.0f} s on {res['workers']} workers "
         f"({res['timings']['cases']} cases, {res['timings']['episodes_on_disk']} episodes on disk).", ""]
    L += ["## Goals", "", "| goal | met | detail |", "|---|---|---|"]
    for g in res["goals"]:
        L.append(f"| {g['goal']} | {'yes' if g['met'] else ('no' if g['met'] is False else 'n/a')} | {g['detail']} |")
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
                r = _row(res["pulses"], controller=c, width_ms=w, series=s)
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
                r = _row(res["jerk"], controller=c, amplitude_N=a)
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
                r = _row(res["ramps"], controller=c, rise_s=rise)
                if r is None:
                    cells.append("")
                    continue
                lim, st = r["reference_limit_N"], r["static_lean_N"]
                cells.append(f"{_fmt(r['contact_loss_N'])} ({_fmt(r['contact_loss_fraction'], 2)} / "
                             f"{_fmt(r['contact_loss_static_lean_fraction'], 2)})")
            L.append(f"| {rise:g} s | {lim:.1f} N | {st:.1f} N | " + " | ".join(cells) + " |")
        L += ["", f"![ramps]({figs['ramps']})"]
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


def _save(fig, out: Path, name: str) -> str:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def make_figures(res: dict, out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    ctls = list(dict.fromkeys([r["controller"] for r in res["pulses"] + res["ramps"] + res["jerk"]]))
    if res["pulses"]:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=False)
        for ax, series in zip(axes, (False, True), strict=True):
            widths = sorted({r["width_ms"] for r in res["pulses"] if r["series"] == series})
            _grouped_bars(ax, widths, ctls,
                          lambda c, w, series=series: (_row(res["pulses"], controller=c, width_ms=w,
                                                            series=series) or {}).get("contact_loss_N"),
                          [f"{w} ms" for w in widths],
                          [(_row(res["pulses"], width_ms=w, series=series) or {}).get("reference_limit_N")
                           for w in widths])
            ax.set_yscale("log")
            ax.set_ylabel("first amplitude with loss of foot contact (N)")
            ax.set_title("series of pulses" if series else "single pulse")
        axes[0].legend(fontsize=8)
        figs["pulses"] = _save(fig, out, "fig13_pulses.png")
    if res["ramps"]:
        fig, ax = plt.subplots(figsize=(6, 4))
        rises = sorted({r["rise_s"] for r in res["ramps"]})
        _grouped_bars(ax, rises, ctls,
                      lambda c, r: (_row(res["ramps"], controller=c, rise_s=r) or {}).get("contact_loss_N"),
                      [f"rise {r:g} s" for r in rises],
                      [_row(res["ramps"], rise_s=r)["reference_limit_N"] for r in rises])
        ax.set_ylabel("peak with loss of foot contact (N)")
        ax.legend(fontsize=8)
        figs["ramps"] = _save(fig, out, "ramps.png")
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
