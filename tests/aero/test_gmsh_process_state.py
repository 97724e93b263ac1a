"""gmsh must not change the process it runs in: its initialize() resets SIGPIPE to "terminate",
which killed pytest (exit 141) when a later test broke a pipe, and would kill a worker on a
dropped connection; its Python API also installed a SIGINT handler, which fails off the main
thread (a thread-pool job runner)."""

from __future__ import annotations

import os
import threading

import pytest

gmsh = pytest.importorskip("gmsh")


def _broken_pipe_kills_a_child() -> bool:
    r, w = os.pipe()
    os.close(r)
    pid = os.fork()
    if pid == 0:  # the child inherits the signal dispositions: write to the closed pipe
        try:
            os.write(w, b"x")
            os._exit(0)
        except BrokenPipeError:
            os._exit(3)
    os.close(w)
    _, status = os.waitpid(pid, 0)
    return os.WIFSIGNALED(status)


def _init_and_finalize():
    from fragmodel.aero.openfoam.mesh import _gmsh_initialize

    _gmsh_initialize(gmsh)
    gmsh.finalize()


def test_gmsh_leaves_sigpipe_ignored_in_the_main_thread():
    assert not _broken_pipe_kills_a_child()
    _init_and_finalize()
    assert not _broken_pipe_kills_a_child(), "after gmsh, a broken pipe killed the process"


def test_gmsh_runs_off_the_main_thread_and_leaves_sigpipe_ignored():
    errors = []

    def run():
        try:
            _init_and_finalize()
        except Exception as exc:  # collected and asserted below
            errors.append(exc)

    t = threading.Thread(target=run)
    t.start()
    t.join(60)
    assert not errors, errors
    assert not _broken_pipe_kills_a_child()
