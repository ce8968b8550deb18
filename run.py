#!/usr/bin/env python3
"""Set up the project's virtual environment if needed, then run the demo or the tests.

    python3 run.py demo            # the main job
    python3 run.py test [ARGS]     # the whole test suite (ARGS go to pytest)

Needs only python3 (3.11 or newer) and access to PyPI. The environment lives in .venv/ at the
repository root and holds exactly the versions pinned in requirements.txt. It is rebuilt only when
requirements.txt, setup.py or package.xml change, so running this again is cheap and safe.
On Debian without the python3-venv package (no ensurepip), pip itself is fetched from PyPI.
"""

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import urllib.parse
import urllib.request
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
PYTHON = VENV / "bin" / "python"
STAMP = VENV / ".trajectory_server-installed"
INPUTS = ("requirements.txt", "setup.py", "setup.cfg", "package.xml")
PIP_VERSION = "26.3"
PYPI_SIMPLE = "https://pypi.org/simple/pip/"


def log(message):
    print(f"[run.py] {message}", flush=True)


def fingerprint():
    digest = hashlib.sha256()
    for name in INPUTS:
        digest.update((ROOT / name).read_bytes())
    digest.update(sys.version.encode())
    return digest.hexdigest()


def bootstrap_pip():
    """Install pip into a venv made without it: run pip from its own wheel, found on PyPI's simple
    index (the one pip itself reads) and checked against the sha256 the index gives."""
    with urllib.request.urlopen(PYPI_SIMPLE, timeout=60) as reply:
        index = reply.read().decode()
    name = f"pip-{PIP_VERSION}-py3-none-any.whl"
    found = re.search(r'href="([^"]*/' + re.escape(name) + r')#sha256=([0-9a-f]{64})"', index)
    if not found:
        sys.exit(f"[run.py] {name} is not on {PYPI_SIMPLE}")
    url, sha256 = urllib.parse.urljoin(PYPI_SIMPLE, found.group(1)), found.group(2)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        with urllib.request.urlopen(url, timeout=120) as reply:
            path.write_bytes(reply.read())
        if hashlib.sha256(path.read_bytes()).hexdigest() != sha256:
            sys.exit(f"[run.py] the pip wheel from {url} does not match its sha256")
        subprocess.run([str(PYTHON), str(path / "pip"), "install", "--quiet", str(path)],
                       check=True)


def ensure_venv():
    wanted = fingerprint()
    if STAMP.exists() and STAMP.read_text() == wanted:
        return
    if sys.version_info < (3, 11):
        sys.exit(f"[run.py] needs Python 3.11 or newer, this is {sys.version.split()[0]}")
    log("setting up .venv (pinned dependencies from requirements.txt; takes about a minute)")
    if VENV.exists():
        shutil.rmtree(VENV)
    try:
        if os.environ.get("TRAJECTORY_SERVER_NO_ENSUREPIP"):  # lets the tests try the fallback
            raise subprocess.CalledProcessError(1, "ensurepip")
        venv.EnvBuilder(with_pip=True).create(VENV)
    except (subprocess.CalledProcessError, OSError):
        log("this python has no ensurepip (Debian without python3-venv): fetching pip from PyPI")
        if VENV.exists():
            shutil.rmtree(VENV)
        venv.EnvBuilder(with_pip=False).create(VENV)
        bootstrap_pip()
    pip = [str(PYTHON), "-m", "pip", "--disable-pip-version-check"]
    subprocess.run(pip + ["install", "--quiet", "-r", str(ROOT / "requirements.txt")], check=True)
    subprocess.run(pip + ["install", "--quiet", "--no-deps", "--no-build-isolation", "-e",
                          str(ROOT)], check=True)
    # colcon/ros2-run layout puts the console script in lib/trajectory_server/; expose it on PATH.
    script = VENV / "bin" / "trajectory_server"
    script.unlink(missing_ok=True)
    script.symlink_to(VENV / "lib" / "trajectory_server" / "trajectory_server")
    STAMP.write_text(wanted)


def main(argv):
    if not argv or argv[0] not in ("demo", "test"):
        sys.exit(__doc__)
    ensure_venv()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    if argv[0] == "demo":
        command = [str(PYTHON), "-m", "trajectory_server", "demo", *argv[1:]]
    else:
        command = [str(PYTHON), "-m", "pytest", *(argv[1:] or ["-q", "test"])]
    return subprocess.call(command, cwd=ROOT, env=env)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
