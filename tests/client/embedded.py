"""A real embedded catalogue server for client, batch and browser tests: ``fragcat serve`` in a
subprocess on SQLite in a temporary directory (what a newcomer runs), with an API key."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
FRAGCAT = [sys.executable, "-m", "services.api.cli"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def env(**extra: str) -> dict:
    e = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
    e["PYTHONPATH"] = str(REPO)
    e.update(extra)
    return e


def run(args: list[str], cwd: Path, timeout: float = 120, **extra_env) -> subprocess.CompletedProcess:
    return subprocess.run(
        FRAGCAT + args, cwd=cwd, env=env(**extra_env), capture_output=True, text=True, timeout=timeout
    )


class EmbeddedServer:
    """``fragcat serve`` on SQLite under ``workdir``; ``url`` and ``key`` once started."""

    def __init__(self, workdir: Path, **settings: str) -> None:
        self.workdir = Path(workdir)
        self.settings = {"FRAGCAT_JOB_WORKERS": "1", **settings}
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.key = ""
        self.proc: subprocess.Popen | None = None

    def start(self, wait: bool = True) -> EmbeddedServer:
        r = run(["db", "upgrade"], self.workdir)
        assert r.returncode == 0, r.stderr
        r = run(["apikey", "create", "--name", "tests"], self.workdir)
        assert r.returncode == 0, r.stderr
        self.key = r.stdout.strip()
        self.proc = subprocess.Popen(
            FRAGCAT + ["serve", "--port", str(self.port), "--log-level", "warning"],
            cwd=self.workdir,
            env=env(**self.settings),
            stdout=subprocess.DEVNULL,
            stderr=open(self.workdir / "serve.log", "w"),  # noqa: SIM115 - closed with the process
        )
        if wait:
            self.wait_healthy()
        return self

    def wait_healthy(self, timeout_s: float = 60.0) -> None:
        t0 = time.monotonic()
        while True:
            assert self.proc is not None and self.proc.poll() is None, (
                f"fragcat serve exited: {(self.workdir / 'serve.log').read_text()[-2000:]}"
            )
            try:
                if httpx.get(self.url + "/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            assert time.monotonic() - t0 < timeout_s, f"server not healthy after {timeout_s} s"
            time.sleep(0.2)

    def stop(self) -> str:
        """Stop the server; returns its log (stderr)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        log = self.workdir / "serve.log"
        return log.read_text() if log.exists() else ""
