"""Ctrl-C held as a flag while a block runs, for code that must not stop half-way (main thread only: elsewhere
Python cannot take SIGINT, and its own handling stays)."""

from __future__ import annotations

import signal
import threading


class HeldCtrlC:
    """`with HeldCtrlC() as c:` ... then `c.pressed` says whether Ctrl-C came meanwhile."""

    def __init__(self) -> None:
        self.pressed = False
        self._old = None

    def __enter__(self) -> "HeldCtrlC":
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, _signum, _frame) -> None:
        self.pressed = True

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None
