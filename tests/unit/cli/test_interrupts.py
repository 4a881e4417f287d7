"""A Ctrl-C that a library swallows is raised again at the command's next check; a SIGTERM is
never raised where it lands, only at the checks (docs/signals.md).

trimesh's optional imports catch BaseException: a Ctrl-C landing while `trotter tune` or
`trotter upload` imports it used to be lost, and the tuning ran to its end (the stream on)."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from app.cli import common


@pytest.fixture(autouse=True)
def _ctrl_c_as_in_a_terminal():
    """As in a terminal: a job started in the background by a shell inherits Ctrl-C ignored."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _swallowed(signum: int) -> None:
    try:
        os.kill(os.getpid(), signum)
        signal.pthread_kill(threading.get_ident(), 0)  # lets the handler run here
    except BaseException:  # as trimesh's optional imports do
        pass


@pytest.mark.parametrize(
    ("signum", "kind"), [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, common.Terminated)]
)
def test_a_swallowed_interrupt_is_raised_again_at_the_next_check(signum, kind):
    with common.handle_signals():
        _swallowed(signum)
        with pytest.raises(kind) as caught:
            common.raise_if_interrupted()
    assert common.interrupted_exit_code(caught.value) == 128 + signum


def _deliver(signum: int) -> None:
    os.kill(os.getpid(), signum)
    signal.pthread_kill(threading.get_ident(), 0)  # lets the handler run here


def test_a_sigterm_raises_nothing_where_it_lands_and_runs_the_emergency_stop_at_once():
    from app.core import signals

    stopped = threading.Event()
    previous = signal.getsignal(signal.SIGTERM)
    with common.handle_signals(), signals.on_sigterm(stopped.set):
        _deliver(signal.SIGTERM)  # no exception here: a library's code would run on
        assert stopped.wait(10), "the watcher thread did not run the stop"
        assert signals.wait(10)
        _deliver(signal.SIGTERM)  # a second one changes nothing
        with pytest.raises(common.Terminated) as caught:
            common.raise_if_interrupted()
        common.interrupt_handled()
        common.raise_if_interrupted()  # handled: not raised again
    assert common.interrupted_exit_code(caught.value) == 143
    assert signals.received() is None  # the next command starts afresh
    assert signal.getsignal(signal.SIGTERM) is previous


def test_a_handled_interrupt_is_not_raised_again_and_none_is_left_after_the_command():
    with common.handle_signals():
        common.raise_if_interrupted()  # nothing came: nothing raised
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            signal.pthread_kill(threading.get_ident(), 0)
        common.interrupt_handled()
        common.raise_if_interrupted()
        _swallowed(signal.SIGINT)
    common.raise_if_interrupted()  # outside a command: forgotten
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_ignored_ctrl_c_stays_ignored():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with common.handle_signals():
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGINT)
        signal.pthread_kill(threading.get_ident(), 0)
        common.raise_if_interrupted()
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_tune_stops_on_a_ctrl_c_swallowed_during_its_setup(monkeypatch, capsys):
    from app.cli import main, tune

    setup = tune._run

    def setup_then_a_swallowed_ctrl_c(args):
        run = setup(args)
        _swallowed(signal.SIGINT)
        return run

    monkeypatch.setattr(tune, "_run", setup_then_a_swallowed_ctrl_c)
    code = main(["tune", "--trials", "50", "--worlds", "1", "--cycles", "1", "--quiet"])
    err = capsys.readouterr().err
    assert code == 130, err
    assert "stopped by Ctrl-C" in err and "Traceback" not in err
