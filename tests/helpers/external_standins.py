"""Stand-ins for what the External Mode server drives, for server tests run in process."""

import threading

from brahma.hil.external.protocol import RunReport
from brahma.wire.schema import NodeState


class StandInRunControl:
    """A run control whose run is STOPPED at `tick`: each command is noted in `calls` (under a
    lock, so the server's request thread may call it) and returns `tick` at once."""

    def __init__(self, tick: int):
        self.lock = threading.Lock()
        self.calls: list[str] = []
        self.command_tick = tick  # not `tick`: a subclass may keep its own loop's tick there

    def _call(self, name: str) -> int:
        with self.lock:
            self.calls.append(name)
        return self.command_tick

    def start(self) -> int:
        return self._call("start")

    def stop(self) -> int:
        return self._call("stop")

    def reset(self) -> int:
        return self._call("reset")

    def estop(self) -> int:
        return self._call("estop")

    def status(self) -> RunReport:
        return RunReport(NodeState.STOPPED, self.command_tick)
