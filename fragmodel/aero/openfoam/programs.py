"""Finding and running the OpenFOAM programs (Debian's ``openfoam`` package, v1912) and gmsh.

Every OpenFOAM program needs ``WM_PROJECT_DIR`` (the package's ``/usr/share/openfoam``);
without it they stop with "Could not find mandatory etc entry 'controlDict'". It is set in
the child's environment only (:func:`openfoam_env`), never in this process.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
from pathlib import Path

__all__ = ["OPENFOAM_PROGRAMS", "missing_programs", "openfoam_env", "run_program", "ProgramError"]

#: OpenFOAM programs the backend calls (mesh conversion, solver).
OPENFOAM_PROGRAMS = ("gmshToFoam", "setFields", "rhoCentralFoam")

#: Where Debian's package keeps its etc/ tree; override with the environment variable.
DEFAULT_WM_PROJECT_DIR = "/usr/share/openfoam"


class ProgramError(RuntimeError):
    """An OpenFOAM program exited with an error; ``log_tail`` holds the end of its output."""

    def __init__(self, message: str, log_tail: str = ""):
        super().__init__(message)
        self.log_tail = log_tail


def _project_dir() -> str:
    return os.environ.get("WM_PROJECT_DIR") or DEFAULT_WM_PROJECT_DIR


def missing_programs() -> list[str]:
    """Names of the programs (and the gmsh Python module) this backend needs but cannot find.

    Returns an empty list when the backend is usable. Entries: OpenFOAM executables not on
    PATH, ``"gmsh (python module)"`` when ``import gmsh`` would fail, and
    ``"WM_PROJECT_DIR=<dir> (OpenFOAM etc/ directory)"`` when that directory has no
    ``etc/controlDict``.
    """
    missing = [p for p in OPENFOAM_PROGRAMS if shutil.which(p) is None]
    if importlib.util.find_spec("gmsh") is None:
        missing.append("gmsh (python module)")
    if not missing and not (Path(_project_dir()) / "etc" / "controlDict").is_file():
        missing.append(f"WM_PROJECT_DIR={_project_dir()} (OpenFOAM etc/ directory)")
    return missing


def openfoam_env() -> dict:
    """The environment for an OpenFOAM child process (this process's, plus WM_PROJECT_DIR)."""
    env = dict(os.environ)
    env["WM_PROJECT_DIR"] = _project_dir()
    env.setdefault("FOAM_SIGFPE", "1")  # a floating-point exception stops the run (divergence)
    return env


def tail(text: str | bytes, n_lines: int = 40) -> str:
    """The last ``n_lines`` lines of a log."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    return "\n".join(text.splitlines()[-n_lines:])


def run_program(args: list[str], case_dir: Path, timeout_s: float = 600.0) -> str:
    """Run an OpenFOAM utility in ``case_dir`` to completion and return its output.

    Raises
    ------
    ProgramError when it exits non-zero or times out (with the output's tail).
    """
    try:
        env = {**openfoam_env(), "PWD": str(Path(case_dir).resolve())}
        proc = subprocess.run(args, cwd=case_dir, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired as exc:
        raise ProgramError(f"{args[0]} did not finish within {timeout_s} s",
                           tail(exc.output or b"")) from None
    except FileNotFoundError:
        raise ProgramError(f"{args[0]}: program not found (install Debian's 'openfoam' package)") from None
    out = proc.stdout.decode("utf-8", "replace")
    if proc.returncode != 0:
        raise ProgramError(f"{args[0]} failed with exit code {proc.returncode}", tail(out))
    return out
