#!/usr/bin/env python3
"""Set up the project's virtual environment if needed, then run the demo or the tests.

    python3 run.py demo            # the main job
    python3 run.py test [ARGS]     # the whole test suite (ARGS go to pytest)

Needs only python3 (3.11 or newer) and access to PyPI. The environment lives in .venv/ at the
repository root and holds exactly the versions pinned in requirements.txt. It is rebuilt only when
requirements.txt, setup.py or package.xml change, so running this again is cheap and safe.
On Debian without the python3-venv package (no ensurepip), pip itself is fetched from PyPI.

The pip wheels have no control_msgs, so the first set-up also builds the part of it the node
serves (interfaces/control_msgs: FollowJointTrajectory and its messages) into .venv/ with CMake,
again only when those definitions or requirements*.txt change. That needs a C/C++ compiler (the
system's cc/c++, else zig from PyPI) and Python's headers; without them set-up says so in one line
and goes on, and the node starts without its FollowJointTrajectory action.
"""

import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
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
PIP = [str(PYTHON), "-m", "pip", "--disable-pip-version-check"]

INTERFACES = ROOT / "interfaces" / "control_msgs"
CONTROL_INPUTS = ("requirements.txt", "requirements-build.txt", "requirements-zig.txt")
CONTROL_STAMP = VENV / ".control_msgs-built"
CONTROL_FILES = VENV / ".control_msgs-files"  # what the last build installed (a rebuild removes)
CONTROL_LOG = VENV / "control_msgs-build.log"
WITHOUT_CONTROL = "the node starts without ~/follow_joint_trajectory and ~/controller_state"
# The wheels' exported CMake targets name the include folders of the machine that built them.
WHEEL_INCLUDE = re.compile(
    r"/opt/python/[^/;\"]+/(?:lib/python3\.\d+/site-packages/(numpy)/_?core/include"
    r"|include/python3\.\d+)")


def log(message):
    print(f"[run.py] {message}", flush=True)


def fingerprint(paths, *words):
    """sha256 over the files (path and content), the words and this Python's version."""
    digest = hashlib.sha256()
    for path in paths:
        digest.update(f"{path.relative_to(ROOT)}\0".encode() + path.read_bytes())
    for word in (*words, sys.version):
        digest.update(f"{word}\0".encode())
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
    wanted = fingerprint([ROOT / name for name in INPUTS])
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
    subprocess.run(PIP + ["install", "--quiet", "-r", str(ROOT / "requirements.txt")], check=True)
    subprocess.run(PIP + ["install", "--quiet", "--no-deps", "--no-build-isolation", "-e",
                          str(ROOT)], check=True)
    # colcon/ros2-run layout puts the console script in lib/trajectory_server/; expose it on PATH.
    script = VENV / "bin" / "trajectory_server"
    script.unlink(missing_ok=True)
    script.symlink_to(VENV / "lib" / "trajectory_server" / "trajectory_server")
    STAMP.write_text(wanted)


def compilers():
    """Which C/C++ compilers the control_msgs build would use, in words: CC and CXX when both
    are set, else 'system' (cc and c++ on PATH), else 'zig' (ziglang from PyPI).
    TRAJECTORY_SERVER_COMPILER=zig or =none forces one (to try those paths where cc exists)."""
    forced = os.environ.get("TRAJECTORY_SERVER_COMPILER", "")
    if forced in ("zig", "none"):
        return forced
    if os.environ.get("CC") and os.environ.get("CXX"):
        return f"CC={os.environ['CC']} CXX={os.environ['CXX']}"
    if shutil.which("cc") and shutil.which("c++"):
        return "system"
    return "zig"


def python_headers():
    """Whether this Python's C headers are installed (Debian: python3-dev); the generated Python
    bindings include Python.h."""
    return (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file()


def zig_compilers():
    """CC and CXX wrappers around zig from PyPI (single executables, as CMake wants them)."""
    subprocess.run(PIP + ["install", "--quiet", "-r", str(ROOT / "requirements-zig.txt")],
                   check=True)
    zig = next(VENV.glob("lib/python3*/site-packages/ziglang/zig"))
    wrappers = {}
    for variable, mode in (("CC", "cc"), ("CXX", "c++")):
        wrapper = VENV / "bin" / f"zig-{mode}"
        wrapper.write_text(f'#!/bin/sh\nexec "{zig}" {mode} "$@"\n')
        wrapper.chmod(0o755)
        wrappers[variable] = str(wrapper)
    return wrappers


def patch_wheel_include_dirs(share, python_include, numpy_include):
    """Point the wheels' CMake files at this Python's and this numpy's include folders (the
    ros-jazzy wheels name /opt/python/cp3XX-cp3XX/... of their build machine). Idempotent; a
    reinstalled wheel needs it again. Returns how many files changed."""
    def local(match):
        return numpy_include if match.group(1) else python_include

    changed = 0
    for path in share.glob("*/cmake/*.cmake"):
        text = path.read_text()
        patched = WHEEL_INCLUDE.sub(local, text)
        if patched != text:
            path.write_text(patched)
            changed += 1
    return changed


def remove_previous_control_msgs():
    """Delete what the last control_msgs build installed: its own folders (control_msgs in
    include/, share/ and site-packages/, its egg-info) whole, its other files one by one. No
    removed definition stays, and no empty control_msgs namespace package stays importable."""
    if not CONTROL_FILES.exists():
        return
    for line in CONTROL_FILES.read_text().splitlines():
        path = Path(line)
        if not line or not path.is_relative_to(VENV):
            continue
        own = [parent for parent in path.relative_to(VENV).parents
               if parent.name == "control_msgs" or parent.name.startswith("control_msgs-")]
        if own:
            shutil.rmtree(VENV / own[-1], ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    CONTROL_FILES.unlink()


def build_control_msgs(compiler_env):
    """Configure, build and install interfaces/control_msgs into .venv with the venv's CMake and
    Ninja; True when it worked (output in CONTROL_LOG)."""
    numpy_include = subprocess.run([str(PYTHON), "-c", "import numpy; print(numpy.get_include())"],
                                   capture_output=True, text=True, check=True).stdout.strip()
    patch_wheel_include_dirs(VENV / "share", sysconfig.get_paths()["include"], numpy_include)
    remove_previous_control_msgs()
    env = dict(os.environ, **compiler_env, AMENT_PREFIX_PATH=str(VENV),
               PATH=f"{VENV / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    cmake = str(VENV / "bin" / "cmake")
    with tempfile.TemporaryDirectory() as build, CONTROL_LOG.open("w") as output:
        steps = {
            "configure": [cmake, "-S", str(INTERFACES), "-B", build, "-G", "Ninja",
                          f"-DCMAKE_MAKE_PROGRAM={VENV / 'bin' / 'ninja'}",
                          f"-DCMAKE_INSTALL_PREFIX={VENV}", f"-DCMAKE_PREFIX_PATH={VENV}",
                          f"-DPython3_EXECUTABLE={PYTHON}", "-DBUILD_TESTING=OFF"],
            "build": [cmake, "--build", build, "--parallel", str(os.cpu_count() or 2)],
            "install": [cmake, "--install", build],
        }
        for name, step in steps.items():
            started = time.monotonic()
            output.write(f"[run.py] {name}: {shlex.join(step)}\n")
            output.flush()
            done = subprocess.run(step, stdout=output, stderr=subprocess.STDOUT, env=env,
                                  check=False)
            output.write(f"[run.py] {name}: exit {done.returncode} after "
                         f"{time.monotonic() - started:.1f} s\n")
            if done.returncode:
                return False
        shutil.copyfile(Path(build) / "install_manifest.txt", CONTROL_FILES)
    return True


def not_built(reason, install=""):
    """The one line set-up prints when it goes on without control_msgs."""
    advice = f" (to get them: apt-get install {install}, then run this again)" if install else ""
    log(f"control_msgs not built: {reason}; {WITHOUT_CONTROL}{advice}")


def ensure_control_msgs():
    """Build control_msgs into .venv once: again when its definitions, the wheels' versions, the
    compilers or the Python headers change. Without a compiler or the headers, say so in one line
    and go on; a failed download or build is tried again on the next run."""
    chosen, headers = compilers(), python_headers()
    definitions = sorted(path for path in INTERFACES.rglob("*") if path.is_file())
    wanted = fingerprint([*definitions, *(ROOT / name for name in CONTROL_INPUTS)],
                         chosen, headers)
    if CONTROL_STAMP.exists() and CONTROL_STAMP.read_text() == wanted:
        return
    # Without the headers nothing is built, so the system's compiler is advised over zig too.
    lacking = [(what, package) for what, package, absent in (
        ("C/C++ compiler", "build-essential", chosen == "none" or chosen == "zig" and not headers),
        ("Python headers (Python.h)", "python3-dev", not headers)) if absent]
    if lacking:
        remove_previous_control_msgs()
        not_built("no " + " and no ".join(what for what, _ in lacking),
                  " ".join(package for _, package in lacking))
        CONTROL_STAMP.write_text(wanted)
        return
    started = time.monotonic()
    log(f"building control_msgs into .venv with {chosen} compilers (about a minute"
        f"{'; with zig 5 the first time on a machine' if chosen == 'zig' else ''})")
    try:
        subprocess.run(PIP + ["install", "--quiet", "-r", str(ROOT / "requirements-build.txt")],
                       check=True)
    except subprocess.CalledProcessError as error:
        return not_built(f"its build tools did not install ({error})")
    try:
        compiler_env = zig_compilers() if chosen == "zig" else {}
    except (subprocess.CalledProcessError, StopIteration) as error:
        return not_built(f"no C/C++ compiler, and zig from PyPI did not install ({error!r})",
                         "build-essential")
    if not build_control_msgs(compiler_env):
        return not_built(f"the build failed (see {CONTROL_LOG})",
                         "build-essential" if chosen == "zig" else "")
    log(f"built control_msgs in {time.monotonic() - started:.0f} s")
    CONTROL_STAMP.write_text(wanted)


def main(argv):
    if not argv or argv[0] not in ("demo", "test"):
        sys.exit(__doc__)
    ensure_venv()
    ensure_control_msgs()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    if argv[0] == "demo":
        command = [str(PYTHON), "-m", "trajectory_server", "demo", *argv[1:]]
    else:
        command = [str(PYTHON), "-m", "pytest", *(argv[1:] or ["-q", "test"])]
    return subprocess.call(command, cwd=ROOT, env=env)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
