"""Mutation testing of the modules that decide results: ``make mutation`` runs it from scratch and writes
docs/mutation.md.

    python tools/mutation.py run       # rm -rf mutants; mutmut run (timed); then the report
    python tools/mutation.py report    # the report of the mutants/ directory as it is

mutmut (configured under [tool.mutmut] in pyproject.toml) copies the package into mutants/, mutates the
listed modules function by function, and runs, for each mutant, the in-process tests that reach the
mutated function. The report reads ``mutmut results --all true`` and counts, per module, the mutants
killed, survived, timed out and those no test reaches. A survivor listed in tools/mutation_equivalent.json
is an equivalent mutant (it cannot change behaviour; the file says why); any other survivor is a gap in
the tests and is listed by name. The classes of bug that once survived the whole suite (issue 19) are
checked by function: none of their mutants may survive.
"""

from __future__ import annotations

import argparse
import ast
import datetime
import difflib
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTMUT = Path(sys.executable).with_name("mutmut")
EQUIVALENT = ROOT / "tools" / "mutation_equivalent.json"
TIMING = ROOT / "mutants" / "bipedbc_run.json"
FIXTURES = ROOT / ".mutation-fixtures"
"""Where tests/conftest.py's ``built_once`` keeps the demonstration datasets and tiny models of the test fixtures
during a mutation run (built once from the unmutated code, copied for each mutant)."""
FIXTURE_TESTS = ["tests/test_learning.py", "tests/test_bc.py", "tests/test_distill.py"]
REPORT = ROOT / "docs" / "mutation.md"
STATS = ROOT / "mutants" / "mutmut-stats.json"
BUDGET_S = 3.0
"""Per function, its module's own tests are taken quickest first up to this many seconds (at least one); the
functions of the GUARDED classes of bug keep all of them."""
FALLBACK = 3
"""How many of the quickest reaching tests a function gets when none of its module's own test files reaches it."""
FIRST_PASS = "bipedbc.evaluation.threshold.x_push_outcome__mutmut_*"
"""The mutants of the first mutmut pass, which exists to collect the stats (which tests reach which function) before
they are narrowed to each module's own tests: a small function whose tests take a second."""

GUARDED = {
    "inputs normalised at inference as in training": ["learning.artifact.xǁLoadedNetǁpredict",
                                                      "learning.artifact.xǁ_WithNormǁ",
                                                      "learning.windows.xǁNormalizerǁ"],
    "controllers act on the estimate, not the truth": ["control.base.xǁBalanceControllerǁstep",
                                                       "control.frc.xǁFRCControllerǁwrench"],
    "validation and test never share an episode with training": ["learning.train.xǁTrainingRunǁ__init__",
                                                                 "data.dataset.x_split_of",
                                                                 "learning.windows.x_load_split"],
    "one tick of sensing latency": ["sim.sensing.xǁSensorArrayǁ__init__", "sim.sensing.xǁSensorArrayǁmeasure"],
    "the reference limit's lean and static bounds": ["sim.limit."],
    "the QP's friction margin": ["control.joint_torque.xǁGRFQPǁ__init__"],
    "the guard's bounds": ["control.bc.guard."],
    "the balance-loss thresholds": ["rollout.balance.xǁBalanceMonitorsǁupdate"],
}
"""Function-name prefixes (after ``bipedbc.``) of each class of bug the tests must catch. mutmut does not mutate
properties and dataclass defaults (the pendulum's static bounds, the thresholds in params.py): tests pin those
values by hand instead (tests/test_limit.py, tests/test_balance.py)."""

def _commit() -> str:
    """The checked-out commit, with ``+changes`` when the tree differs from it."""
    def git(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    return git("rev-parse", "--short", "HEAD") + ("+changes" if git("status", "--porcelain", "--untracked-files=no")
                                                   else "")


def selection(key: str = "tests") -> dict[str, list[str]]:
    """Module path prefix (under src/bipedbc/) -> test files, from [tool.bipedbc.mutation] in pyproject.toml:
    ``tests``, each module's own test files; ``unit``, test files (or single tests, ``file::name``) written for the
    module's functions one by one, every one of them kept."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return config["tool"]["bipedbc"]["mutation"].get(key, {})


def _files_for(module: str, chosen: dict[str, list[str]]) -> set[str]:
    prefixes = [p for p in chosen if module.startswith(p)]
    return {f"tests/{name}" for name in chosen[max(prefixes, key=len)]} if prefixes else set()


def own_tests(function: str, tests: list[str], chosen: dict[str, list[str]], duration: dict[str, float],
              unit: dict[str, list[str]] | None = None) -> list[str]:
    """The tests, of those mutmut saw reach ``function``, that are in its module's own test files: all those of its
    ``unit`` files, then the others quickest first up to BUDGET_S (all of them for a GUARDED function); for a
    function that none of them reaches, the FALLBACK quickest of the others (so that no reachable mutant goes
    unchecked)."""
    module = module_of(function)
    files = _files_for(module, chosen)
    if not files:
        sys.exit(f"mutation: no test selection for {module} under [tool.bipedbc.mutation] in pyproject.toml")
    pinned = _files_for(module, unit or {})  # test files, or single tests (file::name, all its parameters)

    def is_pinned(t: str) -> bool:
        return any(t.startswith(p + "::") or t == p or t.startswith(p + "[") for p in pinned)
    files |= {p.split("::")[0] for p in pinned}

    def quickest(ts):
        return sorted(ts, key=lambda t: (duration.get(t, 0.0), t))
    own = quickest(t for t in tests if t.split("::")[0] in files)
    if not own:
        return quickest(tests)[:FALLBACK]
    if any(function.removeprefix("bipedbc.").startswith(p) for ps in GUARDED.values() for p in ps):
        return own
    kept = [t for t in own if is_pinned(t)]
    spent = 0.0
    for t in own:
        if t in kept:
            continue
        if kept and spent + duration.get(t, 0.0) > BUDGET_S:
            break
        kept.append(t)
        spent += duration.get(t, 0.0)
    return kept


def narrow_stats() -> tuple[int, int]:
    """Rewrite mutmut's stats so that every function keeps only its module's own tests; (before, after) counts."""
    data = json.loads(STATS.read_text())
    STATS.with_name("mutmut-stats.all-tests.json").write_text(STATS.read_text())  # kept to look into the selection
    chosen, unit = selection(), selection("unit")
    by_function = data["tests_by_mangled_function_name"]
    before = sum(len(v) for v in by_function.values())
    data["tests_by_mangled_function_name"] = {f: own_tests(f, v, chosen, data["duration_by_test"], unit)
                                              for f, v in by_function.items()}
    STATS.write_text(json.dumps(data, indent=4))
    return before, sum(len(v) for v in data["tests_by_mangled_function_name"].values())


def results() -> dict[str, str]:
    """Every mutant's name and status, from mutmut's own listing."""
    out = subprocess.run([str(MUTMUT), "results", "--all", "true"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"mutation: mutmut results failed: {out.stderr.strip().splitlines()[-1:]}")
    found = {}
    for line in out.stdout.splitlines():
        m = re.match(r"\s*(bipedbc\.\S+): (.+)$", line)
        if m:
            found[m.group(1)] = m.group(2).strip()
    return found


DIFFS = ROOT / "mutants" / "bipedbc_diffs.json"


def _functions(path: Path) -> dict[str, str]:
    """Every function's source in one of mutmut's mutated files, by name (methods included)."""
    text = path.read_text()
    lines = text.splitlines()
    return {n.name: "\n".join(lines[n.lineno - 1:n.end_lineno]) for n in ast.walk(ast.parse(text))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}


def diff_of(name: str, sources: dict[Path, dict[str, str]] | None = None) -> dict:
    """A mutant as its function and changed lines: {"function", "from", "to"} (stripped lines, joined by
    newlines), from mutmut's mutated copy of the module. Unlike the mutant's number it survives edits elsewhere
    in the function."""
    sources = {} if sources is None else sources
    function, number = name.rsplit("__mutmut_", 1)
    module = re.split(r"\.(?=xǁ|x_)", function, maxsplit=1)[0]
    local = function[len(module) + 1:]
    path = ROOT / "mutants" / "src" / (module.replace(".", "/") + ".py")
    if path not in sources:
        sources[path] = _functions(path)
    fns = sources[path]
    orig = fns[f"{local}__mutmut_orig"].splitlines()[1:]
    mutant = fns[f"{local}__mutmut_{number}"].splitlines()[1:]
    if fns[f"{local}__mutmut_orig"].splitlines()[:1] != fns[f"{local}__mutmut_{number}"].splitlines()[:1]:
        orig, mutant = fns[f"{local}__mutmut_orig"].splitlines(), fns[f"{local}__mutmut_{number}"].splitlines()
        orig[0] = orig[0].replace("__mutmut_orig", "")
        mutant[0] = mutant[0].replace(f"__mutmut_{number}", "")
    removed, added = [], []
    for line in difflib.ndiff(orig, mutant):
        if line.startswith("- "):
            removed.append(line[2:].strip())
        elif line.startswith("+ "):
            added.append(line[2:].strip())
    return {"function": function, "from": "\n".join(removed), "to": "\n".join(added)}


def diffs(names: list[str]) -> dict[str, dict]:
    """:func:`diff_of` for ``names``, cached in mutants/ (a mutant's diff does not change within a run)."""
    cache = json.loads(DIFFS.read_text()) if DIFFS.exists() else {}
    sources: dict[Path, dict[str, str]] = {}
    for n in names:
        if n not in cache:
            cache[n] = diff_of(n, sources)
    if DIFFS.parent.exists():
        DIFFS.write_text(json.dumps(cache, indent=1, ensure_ascii=False))
    return {n: cache[n] for n in names}


def equivalents() -> list[dict]:
    """tools/mutation_equivalent.json: a list of {"function", "from", "to", "why"}."""
    return json.loads(EQUIVALENT.read_text()) if EQUIVALENT.exists() else []


def equivalent_reason(d: dict, listed: list[dict]) -> str | None:
    for e in listed:
        if e["function"] == d["function"] and e["from"] == d["from"] and e["to"] == d["to"]:
            return e["why"]
    return None


def module_of(name: str) -> str:
    """bipedbc.control.frc.xǁFRCControllerǁwrench__mutmut_3 -> control/frc.py"""
    mod = re.split(r"\.xǁ|\.x_", name, maxsplit=1)[0]
    return mod.removeprefix("bipedbc.").replace(".", "/") + ".py"


def report(found: dict[str, str]) -> str:
    listed = equivalents()
    alive = [n for n, st in found.items() if st in ("survived", "timeout")]
    diff = diffs(alive)
    equivalent = {n: r for n in alive if (r := equivalent_reason(diff[n], listed))}
    per_module: dict[str, Counter] = defaultdict(Counter)
    gaps, equiv_hit = [], []
    for name, status in sorted(found.items()):
        mod = module_of(name)
        if status in ("survived", "timeout") and name in equivalent:  # a slow equivalent can time out when loaded
            per_module[mod]["equivalent"] += 1
            equiv_hit.append(name)
        else:
            per_module[mod][status] += 1
            if status == "survived":
                gaps.append(name)
    total = sum(per_module.values(), Counter())
    timing = json.loads(TIMING.read_text()) if TIMING.exists() else {}
    commit = timing.get("commit", _commit())
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
    multiplier = config.get("timeout_multiplier", 15.0)  # mutmut's default
    lines = [
        "# Mutation testing",
        "",
        f"Generated by `make mutation` (`python tools/mutation.py run`) on {datetime.date.today()}, commit {commit}"
        + (f"; the run took {timing['minutes']:.1f} min on {timing['children']} processes" if timing else "")
        + ". Never edit by hand." + (f" ({timing['note']}.)" if timing.get("note") else ""),
        "",
        *([f"**Partial**: {total['not checked']} of {sum(total.values())} mutants were not checked (the run was "
           "stopped; `python tools/mutation.py run --resume` goes on)."] if total["not checked"] else []),
        "",
        "mutmut 3 mutates, function by function, the modules that decide results (list and test selection under "
        "`[tool.mutmut]` in pyproject.toml) and runs the in-process tests that reach each mutant. *Killed*: a "
        f"test failed; *timeout*: the tests ran over {multiplier:g}x their clean time (a hung loop, or a loaded "
        "machine: not counted as killed); *no tests*: no selected test calls "
        "the function; *equivalent*: a survivor that cannot change behaviour, each with its reason in "
        "`tools/mutation_equivalent.json`.",
        "",
        "| module | mutants | killed | timeout | survived | equivalent | no tests | not checked | kill rate |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def row(label: str, c: Counter) -> str:
        n = sum(c.values())
        counted = n - c["equivalent"] - c["no tests"] - c["not checked"]
        rate = f"{100 * c['killed'] / counted:.1f} %" if counted else "-"
        return (f"| {label} | {n} | {c['killed']} | {c['timeout']} | {c['survived']} | {c['equivalent']} | "
                f"{c['no tests']} | {c['not checked']} | {rate} |")

    lines += [row(f"`{m}`", c) for m, c in sorted(per_module.items())]
    lines.append(row("**all**", total))
    other = {s: total[s] for s in ("suspicious", "segfault", "skipped") if total[s]}
    lines += ["", "Kill rate: killed / (mutants checked - equivalent - no tests); a timeout counts against it."]
    if other:
        lines.append(f"Also: {', '.join(f'{v} {k}' for k, v in other.items())}.")
    lines += ["", "## The classes of bug that once survived every test", "",
              "| class | mutants | checked | killed | survived (not equivalent) |", "|---|---:|---:|---:|---:|"]
    for label, prefixes in GUARDED.items():
        names = [n for n in found if any(n.removeprefix("bipedbc.").startswith(p) for p in prefixes)]
        checked = [n for n in names if found[n] != "not checked"]
        killed = [n for n in checked if found[n] == "killed"]
        alive = [n for n in checked if found[n] == "survived" and n not in equivalent]
        lines.append(f"| {label} | {len(names)} | {len(checked)} | {len(killed)} | {len(alive)} |")
    lines += ["", f"## Surviving mutants not known to be equivalent ({len(gaps)})", ""]
    lines += [f"- `{n}`: `{diff[n]['from']}` -> `{diff[n]['to']}`".replace("\n", " / ") for n in gaps] or ["None."]
    lines += ["", f"## Equivalent mutants ({len(equiv_hit)}), with the reason", ""]
    lines += [f"- `{n}`: `{diff[n]['to']}`: {equivalent[n]}".replace("\n", " / ") for n in sorted(equiv_hit)] \
        or ["None."]
    used = {(diff[n]["function"], diff[n]["from"], diff[n]["to"]) for n in equiv_hit}
    stale = [e for e in listed if (e["function"], e["from"], e["to"]) not in used]
    if stale:
        lines += ["", f"Listed as equivalent but not a survivor of this run ({len(stale)}; the code changed, or a "
                  "test now kills it): " + ", ".join(f"`{e['function']}`: `{e['to']}`" for e in stale)]
    lines += ["", "Show one with `.venv/bin/mutmut show NAME`; rerun after a test change with "
              "`.venv/bin/mutmut run NAME`."]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("run", "report", "equivalent"))
    ap.add_argument("names", nargs="*", help="equivalent: the mutants (as mutmut names them) to list as equivalent")
    ap.add_argument("--why", help="equivalent: why none of them can change behaviour")
    ap.add_argument("--children", type=int, default=2, help="parallel mutant processes (default 2)")
    ap.add_argument("--out", type=Path, default=REPORT)
    ap.add_argument("--resume", action="store_true",
                    help="run: go on with the mutants/ of an interrupted run (its time adds up), not start over")
    args = ap.parse_args()
    if not MUTMUT.exists():
        sys.exit(f"mutation: {MUTMUT} not found (make .venv installs the dev extra)")
    if args.action == "equivalent":
        if not args.names or not args.why:
            sys.exit("mutation: equivalent needs mutant names and --why")
        listed = equivalents()
        for d in diffs(args.names).values():
            if not equivalent_reason(d, listed):
                listed.append({**d, "why": args.why})
        EQUIVALENT.write_text(json.dumps(listed, indent=1, ensure_ascii=False) + "\n")
        print(f"{EQUIVALENT.name}: {len(listed)} entries")
        return
    if args.action == "run":
        previous = json.loads(TIMING.read_text()) if args.resume and TIMING.exists() else {}
        if args.resume and not (ROOT / "mutants").exists():
            sys.exit("mutation: nothing to resume (no mutants/ directory): run without --resume")
        if not args.resume:
            shutil.rmtree(ROOT / "mutants", ignore_errors=True)
            shutil.rmtree(FIXTURES, ignore_errors=True)
        # two mutants run at once on two cores: each test process uses one thread (PyTorch's and BLAS's pools
        # would otherwise start one thread per core in each, four threads fighting over two cores)
        env = {**os.environ, "BIPEDBC_FIXTURE_CACHE": str(FIXTURES), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "OPENBLAS_NUM_THREADS": "1"}
        commit = previous.get("commit", _commit())
        t0 = time.monotonic()
        print("building the test fixtures' datasets and models once (pytest --setup-only)", flush=True)
        rc = subprocess.run([sys.executable, "-m", "pytest", "-q", "--setup-only", "-p", "no:cacheprovider",
                             "-m", "not slow and not study", *FIXTURE_TESTS], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL).returncode
        if rc != 0:
            sys.exit(f"mutation: building the fixtures failed (pytest exit {rc})")
        mutmut = [str(MUTMUT), "run", "--max-children", str(args.children)]
        try:
            rc = 0
            if not previous.get("narrowed"):
                print("first pass: mutmut's stats (which tests reach which function), then each module's own tests",
                      flush=True)
                rc = subprocess.run([*mutmut, FIRST_PASS], cwd=ROOT, env=env).returncode
                if rc == 0:
                    before, after = narrow_stats()
                    previous["narrowed"] = True
                    print(f"test selection per module: {before} -> {after} (function, test) pairs", flush=True)
            if rc == 0:
                rc = subprocess.run(mutmut, cwd=ROOT, env=env).returncode
        except KeyboardInterrupt:  # mutmut keeps what it finished: --resume goes on from there
            rc = 130
        minutes = previous.get("minutes", 0.0) + (time.monotonic() - t0) / 60
        TIMING.write_text(json.dumps({"minutes": minutes, "children": args.children, "commit": commit,
                                      "complete": rc == 0, "narrowed": previous.get("narrowed", False)}) + "\n")
        if rc != 0:
            print(f"mutation: mutmut run stopped (exit {rc}) after {minutes:.1f} min in all; the report below is "
                  "partial; `python tools/mutation.py run --resume` goes on", file=sys.stderr)
    found = results()
    if not found:
        sys.exit("mutation: no mutants found (run `python tools/mutation.py run` first)")
    args.out.write_text(report(found))
    print(f"wrote {args.out} ({len(found)} mutants)")


if __name__ == "__main__":
    main()
