"""Run the FastAPI app under uvicorn in a background thread of the designer's process.

uvicorn's proxy headers are off: by default it believes ``X-Forwarded-For`` from a loopback
client, so any local program (or a page through a local proxy) could give each wrong token a new
address and never reach the wrong-token limit (``app.access.wrong_tokens``). Behind a reverse proxy
every client is then the proxy's address: see docs/network.md."""

from __future__ import annotations

import threading
import time

import uvicorn
from fastapi import FastAPI


class ApiServer:
    """uvicorn in a daemon thread; ``start`` returns once it is listening."""

    def __init__(self, app: FastAPI, host: str, port: int) -> None:
        config = uvicorn.Config(
            app,
            host=host,
            port=port,
            log_level="warning",
            access_log=False,
            proxy_headers=False,
            forwarded_allow_ips="",
        )
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._server.run, name="api", daemon=True)
        self.host, self.port = host, port

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self, timeout_s: float = 10.0) -> None:
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not self._server.started:
            if not self._thread.is_alive():
                raise OSError(f"the API server could not listen on {self.host}:{self.port}")
            if time.monotonic() > deadline:
                raise OSError(f"the API server did not start on {self.host}:{self.port}")
            time.sleep(0.01)

    def stop(self) -> None:
        self._server.should_exit = True
        self._thread.join(timeout=5.0)
