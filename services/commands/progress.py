"""Progress on stderr for long commands: phases, a status line, a heartbeat while a phase is silent.

On a terminal the status line is rewritten in place (``\\r``); in a log or a pipe a status
line is printed at most every ``period`` seconds of wall time, so a long run shows it is alive
without flooding. Everything goes to stderr: stdout keeps the result (summary or JSON).
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Iterator
from typing import TextIO


class Progress:
    """Progress lines of one command.

    Args:
        name: Prefix of every line (``"simulate"`` gives ``[simulate] ...``).
        enabled: ``False`` prints nothing (``--quiet``).
        period: Least wall time between two status lines when stderr is not a terminal [s].
        stream: Where to write (default ``sys.stderr``).
    """

    def __init__(self, name: str, enabled: bool = True, period: float = 2.0, stream: TextIO | None = None) -> None:
        self.name = name
        self.enabled = enabled
        self.period = period
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0 = time.monotonic()
        self._last = -float("inf")
        self._pending = False  # a rewritten status line is on screen
        self._lock = threading.Lock()

    @property
    def elapsed(self) -> float:
        """Wall time since the command started [s]."""
        return time.monotonic() - self._t0

    def line(self, text: str) -> None:
        """A line that stays (a phase started or finished, a result row)."""
        if not self.enabled:
            return
        with self._lock:
            self._clear()
            print(f"[{self.name}] {text}", file=self.stream, flush=True)

    def status(self, text: str, force: bool = False) -> None:
        """A status that the next one replaces (rewritten on a terminal, throttled to ``period`` elsewhere)."""
        if not self.enabled:
            return
        now = time.monotonic()
        with self._lock:
            if self.tty:
                if force or now - self._last >= 0.1:
                    self.stream.write(f"\r\x1b[K[{self.name}] {text}")
                    self.stream.flush()
                    self._pending = True
                    self._last = now
            elif force or now - self._last >= self.period:
                print(f"[{self.name}] {text}", file=self.stream, flush=True)
                self._last = now

    def close(self) -> None:
        """End a rewritten status line (so that what follows starts on a new line)."""
        with self._lock:
            self._clear()

    def _clear(self) -> None:
        if self._pending:
            self.stream.write("\n")
            self.stream.flush()
            self._pending = False

    @contextlib.contextmanager
    def phase(self, text: str, heartbeat: float = 5.0) -> Iterator[None]:
        """``text ...`` now, ``text: 12 s`` every ``heartbeat`` seconds while the block runs, ``text: done in 14 s``."""
        self.line(f"{text} ...")
        t0 = time.monotonic()
        stop = threading.Event()

        def beat() -> None:
            while not stop.wait(heartbeat):
                self.line(f"{text}: {time.monotonic() - t0:.0f} s")

        thread = threading.Thread(target=beat, name=f"progress:{self.name}", daemon=True) if self.enabled else None
        if thread is not None:
            thread.start()
        try:
            yield
        finally:
            stop.set()
            if thread is not None:
                thread.join(1.0)
        self.line(f"{text}: done in {time.monotonic() - t0:.1f} s")
