"""Real-time scheduling for Trotter's timing threads.

The designer's playback thread, viser's websocket thread and the servo stream thread each sleep
until an absolute deadline, do well under a millisecond of work and sleep again. Under normal
scheduling a busy neighbour (a browser rasterising the 3D view in software, say) delays their
wake-ups by several milliseconds. Linux's SCHED_FIFO policy runs such a thread as soon as it is
due. It needs root or CAP_SYS_NICE (or an ``rtprio`` limit); without them the thread simply stays
at normal priority. The priority is low on the 1-99 scale (above every normal thread, below the
kernel's own); by default the kernel's real-time throttling keeps 5 % of CPU time for normal
threads. Threads a real-time thread starts do not inherit its policy unless asked.
"""

from __future__ import annotations

import os

REALTIME_PRIORITY = 10
HOW_TO_GRANT = "real-time scheduling needs Linux and root, CAP_SYS_NICE or an rtprio limit"


def ask_for_realtime(native_thread_id: int | None = 0, inherited: bool = False) -> bool:
    """Put a thread under SCHED_FIFO at ``REALTIME_PRIORITY``; False if refused.

    ``native_thread_id`` is a ``threading.Thread.native_id``; 0 means the calling thread, None
    (the id of a thread not started yet) is refused.
    ``inherited``: threads it starts from now on run real-time too (else SCHED_RESET_ON_FORK
    starts them at normal priority).
    """
    if native_thread_id is None:
        return False
    try:
        policy = os.SCHED_FIFO if inherited else os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
        os.sched_setscheduler(native_thread_id, policy, os.sched_param(REALTIME_PRIORITY))
    except (AttributeError, OSError):  # not Linux, not permitted, or the thread is gone
        return False
    return True


def is_realtime(native_thread_id: int = 0) -> bool:
    """Whether a thread (0: the calling one) runs under SCHED_FIFO."""
    try:
        policy = os.sched_getscheduler(native_thread_id)
        return policy & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO
    except (AttributeError, OSError):
        return False
