"""A job's owner process is alive only while it runs: a zombie (exited, not yet reaped) is gone.

A killed ``fragcat serve``'s pool children stay zombies until init reaps them (seen for seconds
on these machines): counted alive, their jobs were taken over only at the next reaper sweep and
queued behind everything published at the restart (15-18 s to resume; bench/bench_restart.py).
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time

from services.catalog.jobs.service import owner_alive


def _owner(pid: int) -> str:
    with open(f"/proc/{pid}/stat") as f:
        start = f.read().rsplit(")", 1)[1].split()[19]
    return f"{socket.gethostname()}:{pid}:{start}"


def _state(pid: int) -> str:
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0]


def test_a_running_process_is_alive_and_a_zombie_is_not():
    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        owner = _owner(child.pid)
        assert owner_alive(owner) is True
        child.stdin.close()  # it exits; not waited for, it stays a zombie
        t0 = time.monotonic()
        while _state(child.pid) != "Z":
            assert time.monotonic() - t0 < 10, "the child never exited"
            time.sleep(0.01)
        assert owner_alive(owner) is False, "an exited, unreaped process owns nothing"
    finally:
        child.wait(10)
    assert owner_alive(owner) is False
    assert owner_alive(f"{socket.gethostname()}:{child.pid}:1") is False, "another start time: not the owner"
    assert owner_alive("elsewhere:1:1") is None, "another host: unknown"
