"""``bipedbc console --bench``: how well the console keeps real time on this machine, measured, not tested.

One episode of the chosen pushes runs exactly as a person would record it (the server up, a browser-like
WebSocket client receiving every frame), with a scripted device stream in place of the person: standing still,
then leaning against each push while it acts. Reported: each tick's work (controller, operator body, physics,
recording, frames) and its lateness against the wall clock (median, p99, max, in ms), the ticks that started
more than one period late, the time scale the session ended at, and the frames the client received per second.
"""

from __future__ import annotations

import asyncio
import json
import tempfile
import time
from pathlib import Path

from bipedbc.core.params import SIM
from bipedbc.data.collect import episode_seed
from bipedbc.data.schedule import episode_schedule
from bipedbc.sim.pushes import parse_push

from .server import ConsoleServer
from .session import ConsoleConfig, ConsoleSession


def scripted_stream(pushes, path: Path) -> None:
    """A device stream that leans against each push while it acts (full weight on the foot it pushes towards)."""
    lines = [{"tick": 0, "cop": 0.0}]
    for p in pushes:
        lines.append({"tick": int(round(p.start / SIM.control_period)), "cop": -1.0 if p.amplitude > 0 else 1.0})
        lines.append({"tick": int(round(p.end / SIM.control_period)), "cop": 0.0})
    lines.sort(key=lambda d: d["tick"])
    path.write_text("\n".join(json.dumps(d) for d in lines) + "\n")


def run_console_bench(pushes: tuple[str, ...] = ("paper",), seed: int = 0, sensing: str = "realistic") -> dict:
    import aiohttp

    with tempfile.TemporaryDirectory(prefix="bipedbc-console-bench-") as tmp:
        tmp = Path(tmp)
        if len(pushes) == 1 and pushes[0] in ("paper", "mixed"):
            schedule = episode_schedule(episode_seed(seed, 0), pushes[0])[0]
        else:
            schedule = [parse_push(p) for p in pushes]
        scripted_stream(schedule, tmp / "bench.jsonl")
        session = ConsoleSession(ConsoleConfig(out=tmp / "out", device=str(tmp / "bench.jsonl"), pushes=pushes,
                                               seed=seed, sensing=sensing))
        frames = []

        async def main():
            server = ConsoleServer(session, "127.0.0.1", 0)
            await server.start()
            async with aiohttp.ClientSession() as http:
                ws = await http.ws_connect(server.url.replace("http://", "ws://") + "ws")
                t0 = time.perf_counter()
                session.start()
                while not session.done.is_set():
                    try:
                        msg = await asyncio.wait_for(ws.receive_json(), 0.2)
                    except TimeoutError:
                        continue
                    if msg.get("type") == "frame":
                        frames.append(time.perf_counter())
                wall = time.perf_counter() - t0
                await ws.close()
            await server.stop()
            return wall

        wall = asyncio.run(main())
        session.close()
        if session.error:
            raise RuntimeError(session.error)
        import h5py

        with h5py.File(session.path) as f:
            a = f["data/ep_000000"].attrs
            late, tick = json.loads(a["lateness_ms"]), json.loads(a["tick_ms"])
            simulated = float(a["kept_until_s"]) if a["outcome"] != "lost" else None
            result = {"pushes": json.loads(a["pushes"]), "outcome": str(a["outcome"]),
                      "period_ms": SIM.control_period * 1000, "tick_ms": tick, "lateness_ms": late,
                      "ticks_late": int(a["ticks_late"]), "time_scale": float(a["time_scale"]),
                      "time_scale_changes": json.loads(a["time_scale_changes"]), "wall_s": wall,
                      "simulated_s": simulated, "frames_per_s": (len(frames) - 1) / (frames[-1] - frames[0])
                      if len(frames) > 1 else 0.0}
    return result
