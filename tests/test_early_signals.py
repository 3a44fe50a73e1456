"""SIGINT and SIGTERM in a command's first two seconds (issue 27): while it imports,
parses the model, compiles and forks, every moment ends in one line and exit 130 or 143,
with nothing written. scripts/early_signals.py samples the moments; the figure of the
issue (100 moments) is that script's, this test runs 10 of them."""

import importlib.util
import signal
import sys
from pathlib import Path

import pytest

from rover_sim.studies import interrupts

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "early_signals.py"
spec = importlib.util.spec_from_file_location("early_signals", SCRIPT)
early_signals = importlib.util.module_from_spec(spec)
spec.loader.exec_module(early_signals)


def test_ten_random_moments_in_the_first_two_seconds(capsys):
    # From 0.1 s: before it the interpreter is still starting, none of the project's code
    # has run (the script's own figure includes those moments).
    code = early_signals.main(["--moments", "10", "--start", "0.1", "--seed", "27"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "10 of 10 moments passed" in out


def test_the_script_sees_a_command_that_ignores_the_signal(monkeypatch):
    """The check can fail: a program that ignores SIGINT and ends with 0 is caught."""
    ignores = "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); time.sleep(1)"
    monkeypatch.setattr(early_signals, "PROGRAM", [sys.executable, "-c", ignores])
    problem = early_signals.trial("run", signal.SIGINT, 0.2)
    assert problem is not None and problem.startswith("exit 0, expected 130")


def test_a_swallowed_interrupt_is_not_forgotten():
    """A signal whose exception some code dropped (a __del__, a callback) still stops the
    command: check() raises it again, and received() names it."""
    with interrupts.as_exception():
        try:
            signal.raise_signal(signal.SIGINT)
        except interrupts.Interrupted:
            pass  # swallowed
        assert interrupts.received() == signal.SIGINT
        with pytest.raises(interrupts.Interrupted) as caught:
            interrupts.check()
        assert caught.value.exit_code == 130
    assert interrupts.received() is None


def test_a_signal_inside_a_del_prints_no_traceback(capsys, monkeypatch):
    """The signal arriving in a __del__ (a progress bar's, as seen under SIGTERM during a
    compare): Python cannot raise it from there and would print "Exception ignored" with a
    traceback; the command prints only its one line, and check() raises it again."""

    class Bar:
        def __del__(self):
            signal.raise_signal(signal.SIGTERM)

    # Python's own hook, which prints, rather than pytest's, which turns it into a warning.
    monkeypatch.setattr(sys, "unraisablehook", sys.__unraisablehook__)
    with interrupts.as_exception():
        bar = Bar()
        del bar
        assert interrupts.received() == signal.SIGTERM
        with pytest.raises(interrupts.Interrupted):
            interrupts.check()
    assert "Traceback" not in capsys.readouterr().err


def test_a_signal_after_every_row_is_stored_says_the_rows_are_kept(monkeypatch, tmp_path):
    """SIGTERM while the workers end, after the last row: not 'nothing was written'."""
    from rover_sim.studies import executors, sweep

    leave = executors.ProcessPool.__exit__

    def exit_with_signal(self, *exc):
        leave(self, *exc)  # the workers ended, then the signal
        signal.raise_signal(signal.SIGTERM)

    monkeypatch.setattr(executors.ProcessPool, "__exit__", exit_with_signal)
    study = sweep.Study(("step_carpet",), ("fixed",), 1, overrides=("duration=0.2",))
    with interrupts.as_exception(), pytest.raises(interrupts.Interrupted) as caught:
        sweep.run_study(study, tmp_path / "s", jobs=1, progress=False)
    assert caught.value.exit_code == 143
    assert caught.value.kept.startswith("the study's 1 rows are in "), caught.value.kept
