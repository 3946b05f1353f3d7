"""Child processes of the rig and of its tests, one implementation: started, their stdout read
by a thread (teed to a file if asked; its JSON objects collected, READY among them), their
stderr kept (a file, or a temporary one), stopped in steps.

    node = ChildProcess(argv, "controller", out_path=d / "c.out", err_path=d / "c.err")
    node.wait_ready(time.monotonic() + 60)   # its {"ready": true, ...}, or LaunchError
    node.stop(grace_s=5)                     # SIGINT, SIGTERM, SIGKILL, 5 s apart

A node says it is up with one JSON line {"ready": true, ...} on stdout ({"ready": false,
"error": ...} if it is not); a device node prints none (its first counts are its sign of life).
`ReadyProcess` waits for READY as it starts (`brahma target --ext`, `brahma dashboard`);
the launcher's `NodeProcess` is one of a rig's planned processes.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Self

from brahma.errors import BrahmaError
from brahma.hil.defaults import READY_TIMEOUT_S, STOP_GRACE_S


class LaunchError(BrahmaError):
    """A node did not come up, or the rig could not be started."""


def describe_exit(code: int | None) -> str:
    if code is None:
        return "running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


class ChildProcess:
    """One child process (module docstring). `role` names it in errors; `stop_signals` are
    sent before SIGKILL, `grace_s` apart (none: SIGKILL at once); `own_session` keeps a
    Ctrl-C at the terminal from reaching it (its parent stops it, in order)."""

    def __init__(self, argv: Sequence[str], name: str, *, role: str = "process",
                 out_path: Path | None = None, err_path: Path | None = None,
                 env: Mapping[str, str] | None = None, stdin: bool = False,
                 own_session: bool = False,
                 stop_signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM),
                 grace_s: float = STOP_GRACE_S) -> None:
        self.name, self.role = name, role
        self.out_path, self.err_path = out_path, err_path
        self.stop_signals, self.grace_s = stop_signals, grace_s
        self._err = err_path.open("w+b") if err_path else tempfile.TemporaryFile()
        self._err_text: str | None = None  # kept once the file is closed
        self.proc = subprocess.Popen(list(argv),
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=self._err, text=True,
                                     start_new_session=own_session,
                                     env=None if env is None else dict(env))
        self.pid = self.proc.pid
        self.sent_signals: list[int] = []  # what was sent to it, in order
        self.lines: list[str] = []  # its stdout
        self.messages: list[dict[str, Any]] = []  # the JSON objects among them
        self._ready = threading.Event()
        self._reader = threading.Thread(target=self._read, name=f"read:{name}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        tee = self.out_path.open("w") if self.out_path else contextlib.nullcontext()
        with tee as out:
            for line in self.proc.stdout:
                self.lines.append(line)
                if out is not None:
                    out.write(line)
                    out.flush()
                try:
                    obj = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(obj, dict):
                    self.messages.append(obj)
                    if "ready" in obj:
                        self._ready.set()
        self._ready.set()

    # ---- what it said
    @property
    def ready_message(self) -> dict[str, Any] | None:
        return next((m for m in self.messages if "ready" in m), None)

    @property
    def last_message(self) -> dict[str, Any] | None:
        """The last JSON object it printed (a node's summary at its end)."""
        return self.messages[-1] if self.messages else None

    def output(self, timeout_s: float = 5.0) -> str:
        """Its stdout: all of it once it has ended (waits up to `timeout_s` for the end of
        the pipe), what came so far otherwise."""
        self._reader.join(timeout_s)
        return "".join(self.lines)

    def wait_ready(self, deadline: float) -> dict[str, Any]:
        """Its READY message (by `deadline`, time.monotonic()); LaunchError naming it, its
        exit status and its stderr tail if it fails, ends or is late."""
        while not self._ready.wait(0.05):
            if time.monotonic() > deadline:
                raise LaunchError(self.failure("did not report READY in time"))
        msg = self.ready_message
        if msg is None or msg.get("ready") is not True:
            if msg is None:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.proc.wait(5.0)
            why = (msg or {}).get("error") or "exited before READY"
            raise LaunchError(self.failure(why))
        return msg

    def failure(self, why: str) -> str:
        return (f"node {self.name!r} ({self.role}, pid {self.pid}) {why}; "
                f"{describe_exit(self.proc.poll())}; stderr tail:\n{self.stderr_tail()}")

    def stderr(self) -> str:
        """What it wrote on stderr so far (read at offsets: the child shares the file's
        position, which must not move under it)."""
        if self._err_text is not None:
            return self._err_text
        fd, data = self._err.fileno(), bytearray()
        while chunk := os.pread(fd, 1 << 16, len(data)):
            data += chunk
        return data.decode(errors="replace")

    def stderr_tail(self, lines: int = 15) -> str:
        return "\n".join(self.stderr().splitlines()[-lines:])

    # ---- control
    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                os.kill(self.pid, sig)
                self.sent_signals.append(sig)
            except ProcessLookupError:
                pass

    def send_line(self, text: str) -> None:
        """A line on its standard input (the target's start gate)."""
        if self.proc.stdin is None:
            raise LaunchError(f"node {self.name!r} has no input pipe")
        try:
            self.proc.stdin.write(text + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError) as e:
            raise LaunchError(self.failure(f"did not take its line ({e})")) from None

    @property
    def ended_cleanly(self) -> bool:
        """Exit code 0, or ended by a signal sent to it here (the dashboard's way)."""
        code = self.proc.poll()
        return code == 0 or (code is not None and code < 0 and -code in self.sent_signals)

    def wait(self, timeout_s: float | None) -> int | None:
        """Its exit code once it ended within `timeout_s`; None if it still runs."""
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace_s: float | None = None) -> int:
        """Its stdin closed, then `stop_signals` and SIGKILL, `grace_s` apart, until it ends;
        the exit code. Idempotent."""
        grace = self.grace_s if grace_s is None else grace_s
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()  # EOF: a target still waiting for its start gives up
        for sig in (*self.stop_signals, signal.SIGKILL):
            if self.proc.poll() is not None:
                break
            self.signal(sig)
            if self.wait(grace) is not None:
                break
        code = self.proc.wait()
        self._reader.join(5.0)
        if self._err_text is None:
            self._err_text = self.stderr()
            self._err.close()
        return code

    close = stop

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class ReadyProcess(ChildProcess):
    """A child process waited for as it starts: its READY message is `ready`; LaunchError (its
    stderr tail) if it does not come up within `ready_timeout_s`. Stopped by SIGTERM, then
    SIGKILL (`close`, or the end of a `with`)."""

    def __init__(self, cmd: Sequence[str], ready_timeout_s: float = READY_TIMEOUT_S,
                 env: Mapping[str, str] | None = None, name: str | None = None) -> None:
        super().__init__(cmd, name or " ".join(cmd[:4]), env=env,
                         stop_signals=(signal.SIGTERM,))
        try:
            self.ready = self.wait_ready(time.monotonic() + ready_timeout_s)
        except BaseException:
            self.stop()
            raise
