"""A throw-away Kratos Multiphysics 10.4.4 venv (/tmp/kratos-venv) for the peer runs.

The README of the Kratos peer scripts (benchmarks/cantilever_peers.py --peers DIR) asks
for Python 3.11 or 3.12, so one is looked for by trying candidates (pyenv shims may exist
and not run). Everything is best effort: `kratos_python()` returns the venv's python, or
None with a message why.
"""
import glob
import os
import shutil
import subprocess
import sys

VERSION = "10.4.4"
VENV = "/tmp/kratos-venv"
PACKAGES = [f"{name}=={VERSION}" for name in (
    "KratosMultiphysics", "KratosStructuralMechanicsApplication",
    "KratosLinearSolversApplication", "KratosConstitutiveLawsApplication")]
CHECK = ("import importlib.metadata as m, KratosMultiphysics, "
         "KratosMultiphysics.StructuralMechanicsApplication, "
         "KratosMultiphysics.LinearSolversApplication; print('KRATOS_VERSION=' + m.version('KratosMultiphysics'))")


def _runs(cmd, timeout=120):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired):
        return None


def _installed(py):
    r = _runs([py, "-c", CHECK])   # Kratos prints a banner to stdout: look for the marker
    return r is not None and r.returncode == 0 and f"KRATOS_VERSION={VERSION}" in r.stdout


def find_python():
    """First candidate interpreter that runs and is Python 3.11 or 3.12 with venv."""
    pyenv = os.path.expanduser("~/.pyenv/versions")
    candidates = ["/root/.pyenv/versions/3.12.1/bin/python3", "python3.12", "python3.11",
                  *sorted(glob.glob(f"{pyenv}/3.12*/bin/python3"), reverse=True),
                  *sorted(glob.glob(f"{pyenv}/3.11*/bin/python3"), reverse=True), "python3"]
    for c in candidates:
        exe = c if os.path.isabs(c) else shutil.which(c)
        r = exe and _runs([exe, "-c", "import sys, venv; "
                           "sys.exit(0 if sys.version_info[:2] in ((3, 11), (3, 12)) else 1)"])
        if r is not None and r.returncode == 0:
            return exe
    return None


def kratos_python(log=print):
    """Path of a python with Kratos 10.4.4 installed (creating the venv if needed), or None."""
    py = os.path.join(VENV, "bin", "python")
    if os.path.exists(py) and _installed(py):
        return py
    base = find_python()
    if base is None:
        log("Kratos skipped: no Python 3.11/3.12 found (the Kratos peer scripts ask for 3.11 or 3.12)")
        return None
    log(f"installing Kratos {VERSION} into {VENV} with {base} (once) ...")
    steps = [[base, "-m", "venv", VENV], [py, "-m", "pip", "install", "-q", *PACKAGES]]
    for cmd in steps:
        r = _runs(cmd, timeout=1800)
        if r is None or r.returncode != 0:
            why = "timed out" if r is None else (r.stderr or r.stdout).strip()[-800:]
            log(f"Kratos skipped: `{' '.join(cmd)}` failed: {why}")
            return None
    if not _installed(py):
        log(f"Kratos skipped: `{py} -c \"{CHECK}\"` does not report {VERSION}")
        return None
    return py


if __name__ == "__main__":
    print(kratos_python() or "no Kratos")
    sys.exit(0)
