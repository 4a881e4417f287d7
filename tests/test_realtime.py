"""Real-time scheduling of the timing threads: asked for by default, refused gracefully."""

from __future__ import annotations

import os
import threading

import pytest

from app.cli import build_parser
from app.realtime import HOW_TO_GRANT, ask_for_realtime, is_realtime
from app.session import Session
from tests.browser_helpers import running_designer


def _in_new_thread(function):
    """Run ``function`` in a throwaway thread (its scheduling dies with it); return its result."""
    result = []
    thread = threading.Thread(target=lambda: result.append(function()))
    thread.start()
    thread.join()
    return result[0]


PERMITTED = _in_new_thread(ask_for_realtime)


def test_a_granted_request_really_switches_the_thread_to_sched_fifo():
    granted, fifo_after = _in_new_thread(lambda: (ask_for_realtime(), is_realtime()))
    assert granted == fifo_after
    assert not is_realtime()  # the test's own thread was never touched


def test_a_request_for_a_thread_that_does_not_exist_is_refused_without_raising():
    assert ask_for_realtime(2**31 - 7) is False
    assert is_realtime(2**31 - 7) is False


def test_the_designer_asks_for_its_timing_threads_by_default():
    with running_designer(Session()) as designer:
        assert set(designer.realtime_threads) == {"playback", "websocket"}
        playback = designer._thread.native_id
        if PERMITTED:
            assert designer.realtime
            assert is_realtime(playback)
            assert "SCHED_FIFO" in designer.realtime_summary()
        else:
            assert not designer.realtime
            assert not is_realtime(playback)
            assert HOW_TO_GRANT in designer.realtime_summary()
        assert not is_realtime(threading.main_thread().native_id)


def test_no_realtime_leaves_every_thread_at_normal_priority():
    with running_designer(Session(), realtime=False) as designer:
        assert designer.realtime_threads == {}
        assert not is_realtime(designer._thread.native_id)
        assert designer.realtime_summary() == "normal priority (--no-realtime)"


@pytest.mark.parametrize("command", [["serve"], ["upload"]])
def test_cli_asks_for_realtime_unless_told_not_to(command):
    parser = build_parser()
    assert parser.parse_args(command).realtime is True
    assert parser.parse_args([*command, "--no-realtime"]).realtime is False
    assert parser.parse_args([*command, "--realtime"]).realtime is True


@pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="Linux scheduling only")
def test_the_servo_stream_thread_gets_the_same_treatment():
    from app.servo.controller import ServoController

    controller = ServoController(realtime=True)
    controller.connect("sim")
    plan = Session().active_plan
    controller.upload(plan, cycles=1)
    status = controller.wait(5.0)
    assert status.realtime == PERMITTED
