"""``rover-sim ARGS`` for the tests, in this process.

A new interpreter pays about 1.3 s of CPU importing mujoco, dm_control, numba and scipy
before the command reads its first argument, and the suite calls the command line a few
hundred times, mostly to see one line and exit code 2. In this process those modules are
already imported. What the call returns is what ``subprocess.run(..., text=True)`` would:
the exit code, and stdout and stderr as the command wrote them, an escaped exception as
the traceback the interpreter would print (exit code 1), so that "no traceback" stays a
real check. ``sys.argv`` is the command's during the call, as the provenance records it.

Study workers are spawned from here, new interpreters, where a command forks them: a
test worker has other threads (``executors.ProcessPool``). Tests of the process itself
(signals, the installed script, the environment) call ``subprocess`` directly.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import traceback
from pathlib import Path

from rover_sim import cli


def run(*args: str, cwd: str | Path | None = None) -> subprocess.CompletedProcess:
    args = tuple(str(a) for a in args)
    out, err = io.StringIO(), io.StringIO()
    argv = sys.argv
    sys.argv = ["rover-sim", *args]
    try:
        with (
            contextlib.chdir(cwd or "."),
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
        ):
            try:
                code = cli.main(list(args))
            except SystemExit as exit_:  # argparse's usage errors, --help, --version
                code = exit_.code if isinstance(exit_.code, int) else 0 if exit_.code is None else 1
                if isinstance(exit_.code, str):
                    print(exit_.code, file=sys.stderr)
            except Exception:
                traceback.print_exc()
                code = 1
    finally:
        sys.argv = argv
    return subprocess.CompletedProcess(
        ["rover-sim", *args], code or 0, out.getvalue(), err.getvalue()
    )
