"""What made a result (SPEC section 10): the ``provenance`` object of every run's
summary.json, and so of every row of a sweep's store.

It lives in the sim layer, the lowest one that makes results: the runner attaches it to each
summary, and the studies above read it (the store's ``code_version`` is its ``code_hash``).

The facts that hold for the life of a process (code hash, git state, versions, machine) are
found once per process; the command line and the time, per call. Nothing here needs git:
without a git binary, outside a checkout (an installed wheel) or in a tree git will not read,
``git_revision`` and ``git_dirty`` are null.
"""

from __future__ import annotations

import datetime
import functools
import hashlib
import importlib.metadata
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

import llvmlite.binding
from numba.core import config as numba_config

DISTRIBUTION = "smac-rover-testbed"
#: The folder that holds the rover_sim and smac packages: a checkout's root, or the
#: site-packages of an installed wheel.
BASE = Path(__file__).resolve().parents[2]
#: ``versions`` key -> the distributions that may provide it, the first installed one wins
#: (OpenCV is published under several names).
LIBRARIES = {
    "mujoco": ("mujoco",),
    "numpy": ("numpy",),
    "scipy": ("scipy",),
    "numba": ("numba",),
    "llvmlite": ("llvmlite",),
    "dm_control": ("dm-control",),
    "opencv": (
        "opencv-python-headless",
        "opencv-python",
        "opencv-contrib-python-headless",
        "opencv-contrib-python",
    ),
    "av": ("av",),
}
#: Modules (relative to :data:`BASE`) that never change a run's figures: the command line, the
#: tables, statistics and figures, the claim measurements on finished runs, the sweep
#: machinery, and this module. They are left out of the code hash, so that editing them keeps
#: a sweep's store resumable.
NOT_RESULTS = frozenset(
    {
        "rover_sim/cli.py",
        "rover_sim/analysis/claims.py",
        "rover_sim/analysis/plots.py",
        "rover_sim/analysis/stats.py",
        "rover_sim/sim/provenance.py",
        "rover_sim/studies/compare.py",
        "rover_sim/studies/executors.py",
        "rover_sim/studies/figures.py",
        "rover_sim/studies/golden.py",
        "rover_sim/studies/interrupts.py",
        "rover_sim/studies/report.py",
        "rover_sim/studies/search.py",
        "rover_sim/studies/store.py",
        "rover_sim/studies/sweep.py",
    }
)
# The shipped scenarios' files, as pyproject.toml's package-data ships them: anything else in
# the folder of a checkout is absent from a wheel, and would make the two hashes differ.
SCENARIO_SUFFIXES = (".toml", ".npy")
GIT_TIMEOUT_S = 10.0


def result_files(base: Path = BASE) -> list[str]:
    """The files under ``base`` that decide a result, as sorted POSIX paths relative to
    ``base``: the rover_sim and smac sources but :data:`NOT_RESULTS`, the model folder but
    its documentation (``*.md``) and the shipped scenarios. Hidden files (editors' swap
    files) are never part of a wheel, so they are left out."""
    package = base / "rover_sim"
    found = [p for root in (package, base / "smac") for p in root.rglob("*.py")]
    found += [p for p in (package / "models").rglob("*") if p.is_file() and p.suffix != ".md"]
    found += [p for s in SCENARIO_SUFFIXES for p in (package / "scenarios").glob(f"*{s}")]
    names = {p.relative_to(base).as_posix() for p in found}
    return sorted(
        n for n in names - NOT_RESULTS if not any(part.startswith(".") for part in n.split("/"))
    )


def code_hash(base: Path = BASE) -> str:
    """SHA-256 (hex) of :func:`result_files`: each file's relative path, length and bytes, in
    sorted order, so a checkout and an installed wheel of the same code hash alike."""
    digest = hashlib.sha256()
    for name in result_files(base):
        data = (base / name).read_bytes()
        digest.update(f"{name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


def git_state(root: Path = BASE) -> tuple[str | None, bool | None]:
    """(revision, dirty) of the git checkout whose top level is ``root``; dirty when a
    tracked file differs from the revision (``git describe --dirty``'s sense). (None, None)
    when ``root`` is not a checkout's top level (an installed package, even one in a venv
    inside some checkout), when git is missing, refuses the tree or takes too long."""
    # GIT_DIR and the like (set inside git hooks) would point git at another repository;
    # no optional locks, so that a read-only tree or a concurrent git command is no obstacle.
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}
    env["GIT_OPTIONAL_LOCKS"] = "0"

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            text=True,
            env=env,
            timeout=GIT_TIMEOUT_S,
            check=True,
        ).stdout

    try:
        top, revision = git("rev-parse", "--show-toplevel", "HEAD").splitlines()
        if Path(top).resolve() != root.resolve():
            return None, None
        dirty = bool(git("status", "--porcelain", "--untracked-files=no").strip())
    except (OSError, subprocess.SubprocessError, ValueError):
        return None, None
    return revision, dirty


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else what the platform module knows."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if key.strip() == "model name":
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def numba_cpu() -> str:
    """The CPU that numba compiles smac's loops for (LLVM's name: ``skylake``, ``znver3``,
    ``generic``): NUMBA_CPU_NAME as numba read it, else the host's. smac's loops are
    compiled without fastmath (smac/jit.py), so the target should not change a result:
    recorded to tell if it ever does."""
    return numba_config.CPU_NAME or llvmlite.binding.get_host_cpu_name()


def numpy_simd() -> str:
    """numpy's dispatched SIMD extensions in use in this process, space-separated: "" when
    they are off, as rover_sim turns them off (rover_sim/__init__.py), so that numpy's
    transcendental functions round as the C library's do, whatever the CPU."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    return " ".join(name for name in __cpu_dispatch__ if __cpu_features__.get(name))


def package_version() -> str | None:
    """This package's installed version (null when it runs uninstalled, from a bare tree)."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return None


def library_versions() -> dict[str, str | None]:
    """The installed version of each of :data:`LIBRARIES` (null when not installed)."""
    found: dict[str, str | None] = {}
    for key, distributions in LIBRARIES.items():
        found[key] = None
        for name in distributions:
            try:
                found[key] = importlib.metadata.version(name)
                break
            except importlib.metadata.PackageNotFoundError:
                continue
    return found


@functools.cache
def _process() -> dict:
    """The facts that hold for the life of the process, found once (git and the hash take
    tens of milliseconds)."""
    revision, dirty = git_state()
    return {
        "package": package_version(),
        "git_revision": revision,
        "git_dirty": dirty,
        "code_hash": code_hash(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "numba_cpu": numba_cpu(),
        "numpy_simd": numpy_simd(),
        "versions": library_versions(),
    }


def provenance() -> dict:
    """This process's provenance (SPEC section 10), a new object per call: the package
    version, git revision and dirty flag (null outside a checkout), code hash, Python,
    platform, CPU model, numba's target CPU, library versions, and the command line and UTC
    time (ISO 8601, seconds) of this call. The command is this process's: a sweep's local
    workers (forked) share the sweep's, a Dask worker has its own."""
    fixed = _process()
    return {
        **fixed,
        "versions": dict(fixed["versions"]),
        "command": shlex.join(sys.argv),
        "utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
