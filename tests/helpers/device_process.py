"""A device node in its own process, and this process as the target side of it (a link and the
device boards), as a target would drive it."""

import subprocess
import tempfile

from brahma.hil.device_board import COMMAND_TOPIC, DeviceDac, DeviceQuadrature
from brahma.wire.link import Link
from brahma.wire.schema import Command, CommandCode


class DeviceNodeProcess:
    """The device node process started with `argv` (its stdout piped, its stderr kept in the
    temporary file `stderr`), and this side's `link` to it with the device boards `dac` and
    `quad` (the counter configured with `quad_config`)."""

    def __init__(self, link: Link, argv: list[str], quad_config: dict):
        self.link = link
        self.stderr = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=self.stderr,
                                     text=True)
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
        then the boards released, the link and `stderr` closed. The node's stdout: None if it
        was killed here, what it wrote if it had ended already."""
        out = None
        if self.proc.poll() is None:
            self.link.publish(COMMAND_TOPIC, Command(CommandCode.STOP), tick=0)
            try:
                out, _ = self.proc.communicate(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.communicate()
        else:  # it ended already (killed, or told to stop by another node)
            out, _ = self.proc.communicate()
        for board in (self.quad, self.dac):
            board.release()
        self.link.close()
        self.stderr.close()
        return out
