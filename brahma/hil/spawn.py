"""A child process that says when it is up: one JSON line {"ready": true, ...} on its stdout."""

from __future__ import annotations

import json
import subprocess
import tempfile
import threading
from collections.abc import Sequence
from typing import Self


class ReadyProcess:
    """A child process that prints one JSON line {"ready": true, ...} on stdout when it is up
    (the demo target, `brahma dashboard`); its stderr goes to a temporary file."""

    def __init__(self, cmd: Sequence[str], ready_timeout_s: float = 30.0,
                 env: dict[str, str] | None = None) -> None:
        self._stderr = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(list(cmd), stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=self._stderr, text=True,
                                     env=env)
        line: list[str] = []
        reader = threading.Thread(target=lambda: line.append(self.proc.stdout.readline()),
                                  daemon=True)
        reader.start()
        reader.join(ready_timeout_s)
        try:
            self.ready = json.loads(line[0]) if line else {}
        except json.JSONDecodeError:
            self.ready = {}
        if self.ready.get("ready") is not True:
            self.close()
            raise RuntimeError(f"{' '.join(cmd[:4])} did not start: {self.stderr()[-2000:]}")

    def stderr(self) -> str:
        self._stderr.seek(0)
        return self._stderr.read()

    def close(self) -> int | None:
        """SIGTERM, then SIGKILL after 5 s; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        return self.proc.returncode

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
