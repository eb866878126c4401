"""Child processes of the command line: a service started as ``python -m services.<name>``, ready when its
liveliness token is seen, and never left behind.

:class:`ChildService` starts the process on a free loopback port, waits on the
service's liveliness token ``stepopt/alive/<name>`` (not on a sleep), and stops the
child on exit, on error and on Ctrl-C. On Linux the child also gets
``PR_SET_PDEATHSIG = SIGTERM``, so that it ends even if this process dies without
running its ``finally`` blocks (a crash in a native library, SIGKILL).
"""

from __future__ import annotations

import ctypes
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from types import TracebackType

from services.protocol import Keys
from services.zenoh_session import ZenohConfig, open_session
from stepopt.errors import StepoptError


class LaunchError(StepoptError):
    """A child service could not be started or did not become ready."""


def free_endpoint() -> str:
    """A TCP endpoint ``tcp/127.0.0.1:<port>`` on a port free at the time of the call."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """``prctl(PR_SET_PDEATHSIG, SIGTERM)``: the kernel signals the child when its parent dies (Linux)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except OSError:
        pass


class ChildService:
    """``python -m services.<module> --listen <endpoint> <args>`` as a context manager.

    Args:
        module: Module of ``services`` to run (``"planner"``).
        service: Name of its liveliness token (``stepopt/alive/<service>``).
        args: Extra command-line arguments.
        endpoint: Where the child listens (default: a free loopback port).
        ready_timeout: Longest wait for the liveliness token [s].

    Raises:
        LaunchError: the child exited before it was ready, or was not ready in time
            (its last stderr lines are in the message).
    """

    def __init__(
        self,
        module: str,
        service: str,
        args: Sequence[str] = (),
        endpoint: str | None = None,
        ready_timeout: float = 30.0,
    ) -> None:
        self.module = module
        self.service = service
        self.endpoint = endpoint or free_endpoint()
        self.args = list(args)
        self.ready_timeout = ready_timeout
        self.proc: subprocess.Popen[str] | None = None

    def __enter__(self) -> ChildService:
        cmd = [sys.executable, "-m", f"services.{self.module}", "--listen", self.endpoint, *self.args]
        self.proc = subprocess.Popen(
            cmd,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
        )
        try:
            self._wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def _wait_ready(self) -> None:
        """Wait on the liveliness token; check every 50 ms that the child is still running."""
        assert self.proc is not None
        seen = threading.Event()
        session = open_session(ZenohConfig(connect=(self.endpoint,)))
        try:
            token = session.liveliness().declare_subscriber(
                Keys(None).alive(self.service), lambda sample: seen.set(), history=True
            )
            deadline = time.monotonic() + self.ready_timeout
            while not seen.wait(0.05):
                if self.proc.poll() is not None:
                    raise LaunchError(
                        f"the {self.service} service exited at start (code {self.proc.returncode}): "
                        f"{self._stderr_tail()}"
                    )
                if time.monotonic() > deadline:
                    raise LaunchError(f"the {self.service} service was not ready after {self.ready_timeout:g} s")
            token.undeclare()
        finally:
            session.close()

    def _stderr_tail(self) -> str:
        if self.proc is None or self.proc.stderr is None:
            return ""
        try:
            return self.proc.stderr.read()[-500:].strip()
        except ValueError:
            return ""

    def stop(self, timeout: float = 5.0) -> None:
        """SIGTERM, then SIGKILL after ``timeout`` [s]; idempotent."""
        proc = self.proc
        if proc is None or proc.poll() is not None:
            return
        proc.terminate()
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
