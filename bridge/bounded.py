"""Calls into native code that may never return, given a time limit on a helper thread.

A Python signal handler runs only in the main thread, between bytecodes: a main thread held in
native code with the GIL released (Rerun's ``save`` after its file writer died on a full disk,
Zenoh's session close) never sees SIGINT or SIGTERM. Run on a helper thread instead, such a
call holds nobody: the main thread waits in an interruptible ``join`` and moves on at the limit.

A call left running stays parked in native code for good, and the interpreter's own exit could
wait on it too (Rerun's atexit flush of every recording, a Rust drop that joins its threads):
once its outputs are written, the process then ends with ``os._exit`` (``exit_if_abandoned``).
"""

import os
import sys
import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

_abandoned = threading.Event()
"""Set once a bounded call was left running."""


class NoAnswerError(TimeoutError):
    """A bounded call did not return within its limit (it is left running)."""


def call_bounded(call: Callable[[], T], timeout_s: float) -> T:
    """``call()``'s result or exception, if it returns within ``timeout_s``; else NoAnswerError."""
    outcome: list[tuple[bool, object]] = []

    def target() -> None:
        try:
            outcome.append((True, call()))
        except BaseException as exc:  # handed to the caller, whatever it is
            outcome.append((False, exc))

    thread = threading.Thread(target=target, name="bounded-call", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        _abandoned.set()
        raise NoAnswerError(f"no answer within {timeout_s:g} s")
    returned, value = outcome[0]
    if not returned:
        raise value  # type: ignore[misc]
    return value  # type: ignore[return-value]


def exit_if_abandoned(code: int) -> None:
    """End the process now with ``code`` if a bounded call was left running (module
    docstring); otherwise return."""
    if _abandoned.is_set():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
