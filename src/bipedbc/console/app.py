"""``bipedbc console``: the server, the session and the browser, started and stopped together."""

from __future__ import annotations

import asyncio
import sys
import webbrowser

from bipedbc.core.errors import SimulationError

from .devices import find_board
from .server import ConsoleServer
from .session import BoardReader, ConsoleConfig, ConsoleSession


def run_console(config: ConsoleConfig | None, host: str = "127.0.0.1", port: int = 8765, browser: bool = True,
                recording: dict | None = None) -> dict:
    """Serve the console (``config``) or the viewer (``recording``) until Ctrl-C (or, for a recorded device stream
    without a browser, until its episode is written). Returns the session's status (empty for the viewer)."""
    board = None
    if config is not None and config.device == "board":  # found before anything is written: no board, no session
        board = config.board or find_board()
    session = ConsoleSession(config) if config is not None else None
    reader = None
    if session is not None and session.board:
        replay = session.kind == "file"
        reader = BoardReader(session, config.device if replay else board, replay)
    interrupted = False

    async def main() -> None:
        server = ConsoleServer(session, host, port, recording)
        await server.start()
        print(server.url, flush=True)
        if browser:
            await asyncio.get_running_loop().run_in_executor(None, webbrowser.open, server.url)
        if session is not None:
            session.start()
            if reader is not None:
                reader.start()
        until_done = session is not None and session.kind == "file" and not browser
        told = 0
        try:
            while not ((until_done or session is not None and session.error) and session.done.is_set()):
                await asyncio.sleep(0.1)
                if session is not None and len(session.notices) > told:  # what the page says, in the terminal too
                    for notice in session.notices[told:]:
                        print(f"bipedbc console: {notice}", file=sys.stderr, flush=True)
                    told = len(session.notices)
        finally:
            await server.stop()

    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if session is not None:
            session.close()
    if session is None:
        return {}
    if session.error:
        raise SimulationError(f"the console's loop failed: {session.error}")
    status = session.status()
    status["interrupted"] = interrupted
    if interrupted:
        print("bipedbc console: interrupted; every finished episode is in " + str(session.path), file=sys.stderr)
    return status
