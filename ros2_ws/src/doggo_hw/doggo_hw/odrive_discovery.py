"""Finding a board: ``odrive.find_any`` over USB, with a timeout that really returns."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import odrive
from odrive.utils import Event

#: A finder: (serial hex string, cancellation token) -> board object, or None if cancelled.
Finder = Callable[[str, Event], Any]


def usb_finder(serial: str, cancellation_token: Event) -> Any:
    """Real discovery: ``odrive.find_any`` over USB (returns None once the token is set)."""
    return odrive.find_any(serial_number=serial, cancellation_token=cancellation_token)


def discover(
    serial: str, finder: Finder, timeout_s: float, stop: threading.Event | None = None
) -> Any:
    """Run ``finder`` in a thread; return its board, or None after ``timeout_s`` (or ``stop``).

    The token is set on timeout, which is the only way to stop a 0.5.4 ``find_any`` (its own
    ``timeout`` argument never fires).  Finder exceptions are re-raised.
    """
    token = Event()
    result: dict[str, Any] = {}
    done = threading.Event()

    def run() -> None:
        try:
            result["odrv"] = finder(serial, token)
        except BaseException as exc:  # handed to the caller
            result["exc"] = exc
        finally:
            done.set()

    threading.Thread(target=run, name=f"odrive-find-{serial}", daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while not done.wait(min(0.05, max(0.0, deadline - time.monotonic()))):
        if time.monotonic() >= deadline or (stop is not None and stop.is_set()):
            token.set()
            return None
    if "exc" in result:
        raise result["exc"]
    return result.get("odrv")
