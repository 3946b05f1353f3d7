"""`brahma target --ext` in a child process, for tests and benchmarks."""

from __future__ import annotations

import sys

from brahma.hil.spawn import ReadyProcess
from brahma.wire.link import free_local_port


class TargetProcess(ReadyProcess):
    """`brahma target --ext` in a child process, for tests and benchmarks:

        with TargetProcess("s3cret", "--no-rt", "--duration", "20") as target:
            client = ExternalModeClient.connect(target.endpoint, token="s3cret")
    """

    def __init__(self, token: str, *args: str, port: int | None = None) -> None:
        self.endpoint = f"tcp/127.0.0.1:{port or free_local_port()}"
        self.token = token
        super().__init__([sys.executable, "-m", "brahma.host.cli", "target", "--ext",
                          self.endpoint, f"--token={token}", *args])
