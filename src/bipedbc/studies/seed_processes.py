"""A multi-seed study's pipelines side by side, one process each, on one machine.

One pipeline alone leaves a core idle for a fifth of its time: a training round's two nets take unequal times
(W Net sets the pace, DCM Net's worker waits), and between the steps the pipeline's own process exports graphs,
writes datasets and starts its worker pools. The training seeds' pipelines are independent, so running them at
once lets the operating system give one pipeline's idle core to another's work; every job of a pipeline is the
same deterministic job as when the seeds run one after another, so the results are the same, bit for bit
(tests/test_evaluate.py). It pays only with cores to spare: on 2 cores the same work took 17 % more CPU time and
the study ran slower (docs/scaling.md), so ``bipedbc reproduce --side-by-side`` is opt-in.
The baselines' evaluation cases (frc, frc_i, teleop: the same for every seed) run first,
in a process of their own, into the study's shared evaluation store, so that no pipeline computes them again.

Each process writes its output to ``SEED_DIR/log.txt``; the driver prints the steps of every pipeline as they
come, prefixed with its seed. A Ctrl-C stops every process where it stands: what each finished stays on disk, and
the rerun resumes seed by seed, as it does when they run one after another.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

from bipedbc.core.errors import BipedbcError

STATUS_FILE = "pipeline_status.json"
"""What a pipeline's process reports: ``{"ok": true}`` or ``{"ok": false, "error": ONE_LINE}``."""
LOG_FILE = "log.txt"
POLL_S = 0.5


def _child(fn: Callable, args: tuple, kwargs: dict, log: str, status: str) -> None:
    """A pipeline's process: ``fn(*args, **kwargs)`` with its output in ``log``; its outcome in ``status``."""
    Path(log).parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a", buffering=1) as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        sys.stdout = sys.stderr = f
        try:
            fn(*args, **kwargs)
            outcome = {"ok": True}
        except KeyboardInterrupt:
            outcome = {"ok": False, "interrupted": True, "error": "interrupted"}
        except BipedbcError as e:
            outcome = {"ok": False, "error": str(e)}
        except Exception as e:  # a bug: the traceback goes to the log, the driver reports one line
            import traceback

            traceback.print_exc()
            outcome = {"ok": False, "error": f"{type(e).__name__}: {e} (traceback in {log})"}
        Path(status).write_text(json.dumps(outcome) + "\n")
        sys.stdout.flush()


class _Tail:
    """The new whole lines of a growing log file."""

    def __init__(self, path: Path):
        self.path, self.offset, self.rest = path, path.stat().st_size if path.exists() else 0, ""

    def lines(self) -> list[str]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as f:
            f.seek(self.offset)
            data = f.read()
        self.offset += len(data)
        text = (self.rest + data.decode(errors="replace")).replace("\r", "\n")
        *whole, self.rest = text.split("\n")
        return [w for w in whole if w.strip()]


def run_side_by_side(tasks: dict[str, tuple[Callable, tuple, dict, Path]], show: Callable[[str], bool] = bool
                     ) -> dict[str, dict]:
    """Run every task (name -> (function, args, kwargs, directory)) in a process of its own, all at once; print
    each one's new log lines that ``show`` accepts, as ``[name] line``. Returns name -> outcome (STATUS_FILE's
    content). A Ctrl-C is passed on to every process, waited for, and raised here."""
    ctx = mp.get_context("spawn")
    procs, tails = {}, {}
    for name, (fn, args, kwargs, d) in tasks.items():
        d.mkdir(parents=True, exist_ok=True)
        (d / STATUS_FILE).unlink(missing_ok=True)
        tails[name] = _Tail(d / LOG_FILE)
        procs[name] = ctx.Process(target=_child, args=(fn, args, kwargs, str(d / LOG_FILE), str(d / STATUS_FILE)),
                                  name=f"bipedbc-{name}")
        procs[name].start()

    def echo() -> None:
        for name, tail in tails.items():
            for line in tail.lines():
                if show(line):
                    print(f"[{name}] {line}", flush=True)

    try:
        while any(p.is_alive() for p in procs.values()):
            echo()
            time.sleep(POLL_S)
    except KeyboardInterrupt:
        _stop(procs)
        raise
    echo()
    outcomes = {}
    for name, (_, _, _, d) in tasks.items():
        procs[name].join()
        status = d / STATUS_FILE
        if status.exists():
            outcomes[name] = json.loads(status.read_text())
        else:
            outcomes[name] = {"ok": False, "error": f"its process ended with code {procs[name].exitcode} and no "
                                                    f"report (see {d / LOG_FILE})"}
    if any(o.get("interrupted") for o in outcomes.values()):
        raise KeyboardInterrupt
    return outcomes


def _stop(procs: dict) -> None:
    """Pass a Ctrl-C on to every process still running (a terminal's Ctrl-C reaches them already; a SIGINT sent to
    the driver alone does not), give them time to write what they finished, then end any that hang."""
    time.sleep(1.0)
    for p in procs.values():
        if p.is_alive():
            os.kill(p.pid, signal.SIGINT)
    deadline = time.monotonic() + 60
    for p in procs.values():
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.terminate()
            p.join()
