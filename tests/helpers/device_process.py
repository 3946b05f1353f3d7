"""A device node in its own process, and this process as the target side of it (a link and the
device boards), as a target would drive it."""

from brahma.hil.device_board import COMMAND_TOPIC, DeviceDac, DeviceQuadrature
from brahma.hil.spawn import ChildProcess
from brahma.wire.link import Link
from brahma.wire.schema import Command, CommandCode


class DeviceNodeProcess:
    """The device node process started with `argv` (`node`, a `ChildProcess`: its stdout
    read, its stderr kept; `proc` its Popen), and this side's `link` to it with the device
    boards `dac` and `quad` (the counter configured with `quad_config`)."""

    def __init__(self, link: Link, argv: list[str], quad_config: dict):
        self.link = link
        self.node = ChildProcess(argv, "device", stop_signals=())  # stopped: SIGKILL at once
        self.proc = self.node.proc
        self.dac = DeviceDac(link)
        self.quad = DeviceQuadrature(link, self.dac)
        self.dac.configure()
        self.quad.configure(quad_config)

    def activate(self) -> "DeviceNodeProcess":
        self.dac.activate()
        self.quad.activate()
        return self

    def stop_process(self, timeout_s: float) -> str | None:
        """A STOP command if the node still runs (killed if it has not ended `timeout_s` later),
        then the boards released and the link closed. The node's stdout: None if it was killed
        here, what it wrote if it had ended (also if it ended before, killed or told to stop
        by another node)."""
        killed = False
        if self.node.returncode is None:
            self.link.publish(COMMAND_TOPIC, Command(CommandCode.STOP), tick=0)
            killed = self.node.wait(timeout_s) is None
        self.node.stop()
        for board in (self.quad, self.dac):
            board.release()
        self.link.close()
        return None if killed else self.node.output()
