"""SIGINT and SIGTERM as an exception, so that a command stops at once, ends the workers it
started, keeps what is finished and says so (exit 130 or 143, the shell's 128 + signal).

Python runs signal handlers in the main thread between bytecodes, and MuJoCo's steps are
short, so :class:`Interrupted` arrives within milliseconds wherever the command is. Code
that must not be cut in the middle (writing a finished run's folder and its row) runs
inside :func:`deferred`: a signal arriving there takes effect when it ends.

Before that, from the command line's first instruction (:func:`at_startup`), a signal ends
the process at once with the same one line: nothing has been written yet, and an exception
raised inside an import or a model parser can come out as another exception (numpy's
``ImportError: initialization failed``, dm_control's re-raised parse error). A signal once
received is never forgotten (:func:`received`, :func:`check`): if some code swallows the
exception, the command still stops with the signal's exit code.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)


NOTHING_WRITTEN = "nothing of the interrupted work was written"


def message(signum: int, kept: str = NOTHING_WRITTEN) -> str:
    """The one line an interrupted command prints (after its program name)."""
    return f"interrupted by {signal.Signals(signum).name}: {kept}"


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived; ``exit_code`` is 128 + the signal number. A
    BaseException, as KeyboardInterrupt is: the ``except Exception`` of a user's
    controller, of Dask or of numba must not turn it into an ordinary error."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class _State:
    deferring = 0  # depth of nested deferred() blocks
    pending: int | None = None  # a signal that arrived while deferring
    raised = False  # after the first Interrupted, later signals are only noted
    received: int | None = None  # the first signal since as_exception(), even if swallowed


# How long a signal that arrived during a JIT compilation waits before it is tried again, s.
_RETRY = 0.05


def _in_numba(frame) -> bool:
    while frame is not None:
        if frame.f_globals.get("__name__", "").startswith("numba"):
            return True
        frame = frame.f_back
    return False


@contextmanager
def at_startup(prog: str) -> Iterator[None]:
    """Inside the block, until :func:`as_exception`: SIGINT or SIGTERM prints ``prog:
    interrupted by ...: nothing ... was written`` and exits at once with 128 + the
    signal, whatever is being imported or parsed (nothing else runs: no traceback, no
    exception to misreport). The handlers before it are back after the block."""

    def _exit_now(signum: int, frame) -> None:
        os.write(2, f"{prog}: {message(signum)}\n".encode())
        os._exit(128 + signum)

    previous = {s: signal.signal(s, _exit_now) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def received() -> int | None:
    """The first SIGINT or SIGTERM received inside :func:`as_exception`, or None."""
    return _State.received


def check() -> None:
    """Raise :class:`Interrupted` if a signal arrived whose exception some code swallowed
    (one raised in a ``__del__`` or a callback is printed and dropped by Python)."""
    if _State.received is not None and not _State.deferring:
        raise Interrupted(_State.received)


def _handler(signum: int, frame) -> None:
    if _State.received is None:
        _State.received = signum
    if _State.raised:
        return  # already stopping: let the cleanup finish
    if _State.deferring:
        _State.pending = signum
        return
    if _in_numba(frame):
        # An exception raised inside numba's compiler leaves the kernel half-built (its
        # next call fails with "no compiled object yet"): let the compilation finish and
        # take the signal then, by sending it again shortly.
        timer = threading.Timer(_RETRY, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
        return
    _State.raised = True
    raise Interrupted(signum)


@contextmanager
def as_exception() -> Iterator[None]:
    """Inside the block SIGINT and SIGTERM raise :class:`Interrupted` in the main thread."""
    previous = {s: signal.signal(s, _handler) for s in SIGNALS}
    _State.deferring, _State.pending, _State.raised, _State.received = 0, None, False, None
    hook = sys.unraisablehook
    sys.unraisablehook = functools.partial(_unraisable, hook)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        for s, handler in previous.items():
            signal.signal(s, handler)
        _State.received = None


def _unraisable(previous: Callable, unraisable) -> None:
    """The signal's exception raised where Python cannot pass it on (a ``__del__``, such
    as a progress bar's, or a callback) is not printed as "Exception ignored" with its
    traceback: :func:`check` raises it again where it can be caught."""
    if not isinstance(unraisable.exc_value, Interrupted):
        previous(unraisable)


@contextmanager
def deferred() -> Iterator[None]:
    """A section that a signal does not cut: it is raised when the section ends."""
    _State.deferring += 1
    try:
        yield
    finally:
        _State.deferring -= 1
    if not _State.deferring and _State.pending is not None and not _State.raised:
        _State.raised = True
        raise Interrupted(_State.pending)


def for_worker() -> None:
    """Signal dispositions of a worker process: SIGINT (Ctrl-C reaches the whole process
    group) is left to the parent, which ends its workers itself; SIGTERM exits at once
    through ``SystemExit``, so that temporary files are removed on the way out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit)


class Terminated(SystemExit):
    """A worker's SIGTERM: a subclass, so that it is not taken for a user controller's
    own ``sys.exit()`` (a failure of that run)."""


def _exit(signum: int, frame) -> None:
    raise Terminated(128 + signum)


# The default per-run limit on wall-clock time, s: far beyond any shipped run (the longest
# takes minutes on one core), short of a run that hangs for good.
RUN_TIMEOUT_S = 3600.0


class RunTimeout(BaseException):
    """A run took longer than its limit. A BaseException, so that a user controller's
    ``except Exception`` cannot swallow it."""


@contextmanager
def time_limit(seconds: float, what: str = "--run-timeout") -> Iterator[None]:
    """Raise :class:`RunTimeout` (naming ``what``) in the main thread if the block runs
    longer than ``seconds`` of wall-clock time (SIGALRM; a controller asleep in
    ``time.sleep`` is woken). Elsewhere than in the main thread (a Dask worker's task
    thread) Python cannot take signals, and the block runs unbounded."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _expired(signum: int, frame) -> None:
        if _in_numba(frame):  # as for SIGINT: let the compilation finish first
            signal.setitimer(signal.ITIMER_REAL, _RETRY)
            return
        raise RunTimeout(f"the run took longer than {what} {seconds:g} s of wall-clock time")

    previous = signal.signal(signal.SIGALRM, _expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
