"""Real-time scheduling of the timing threads: asked for by default, refused gracefully."""

from __future__ import annotations

import os
import threading

import pytest

from app.cli import build_parser
from app.core.realtime import HOW_TO_GRANT, ask_for_realtime, is_realtime
from app.runtime.session import Session
from tests.support.browser_helpers import running_designer


def _in_new_thread(function):
    """Run ``function`` in a throwaway thread (its scheduling dies with it); return its result."""
    result = []
    thread = threading.Thread(target=lambda: result.append(function()))
    thread.start()
    thread.join()
    return result[0]


def test_a_granted_request_really_switches_the_thread_to_sched_fifo(realtime_permitted):
    if not realtime_permitted:
        pytest.skip(f"this machine refuses SCHED_FIFO ({HOW_TO_GRANT})")
    assert _in_new_thread(lambda: (ask_for_realtime(), is_realtime())) == (True, True)


def test_threads_a_realtime_thread_starts_are_normal_unless_it_is_inherited(realtime_permitted):
    if not realtime_permitted:
        pytest.skip(f"this machine refuses SCHED_FIFO ({HOW_TO_GRANT})")

    def parent(inherited: bool) -> tuple[bool, bool]:
        ask_for_realtime(inherited=inherited)
        return is_realtime(), _in_new_thread(is_realtime)

    assert _in_new_thread(lambda: parent(False)) == (True, False)
    assert _in_new_thread(lambda: parent(True)) == (True, True)  # viser's callback threads


def test_a_request_for_a_thread_that_does_not_exist_is_refused_without_raising():
    assert ask_for_realtime(2**31 - 7) is False
    assert is_realtime(2**31 - 7) is False


def test_a_request_for_a_thread_not_started_yet_is_refused_without_raising():
    not_started = threading.Thread(target=lambda: None)
    assert not_started.native_id is None
    assert ask_for_realtime(not_started.native_id) is False


def test_the_designer_asks_for_its_timing_threads_by_default(realtime_permitted):
    with running_designer(Session()) as designer:
        assert set(designer.realtime_threads) == {"playback", "websocket"}
        timing = [designer._thread, *designer.websocket_threads]
        assert len(timing) == 2  # the playback clock and viser's one event loop thread
        assert designer.realtime == realtime_permitted
        assert [is_realtime(thread.native_id) for thread in timing] == [realtime_permitted] * 2
        summary = designer.realtime_summary()
        assert ("SCHED_FIFO" if realtime_permitted else HOW_TO_GRANT) in summary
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
@pytest.mark.parametrize("realtime", [True, False])
def test_the_servo_stream_thread_gets_the_same_treatment(realtime, realtime_permitted):
    from app.servo.controller import ServoController

    controller = ServoController(realtime=realtime)
    controller.connect("sim")
    try:
        controller.upload(Session().active_plan, cycles=1)
        status = controller.wait(5.0)
    finally:
        controller.disconnect()
    assert status.realtime == (realtime and realtime_permitted)
