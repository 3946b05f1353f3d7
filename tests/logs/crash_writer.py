"""Child process of test_logs_crash: writes a run log at ~1 kHz until it is killed.

    python crash_writer.py LOG PROGRESS

Each tick logs (tick, t = time.monotonic()) and then records the same pair in PROGRESS
(16 bytes, overwritten in place), so the parent knows what had been generated when it kills.
"""

import os
import struct
import sys
import time

from brahma.logs import RunLogWriter

PROGRESS = struct.Struct("<qd")


def main(log_path: str, progress_path: str) -> None:
    fd = os.open(progress_path, os.O_RDWR | os.O_CREAT, 0o644)
    with RunLogWriter(log_path, {"writer": "crash_writer"}) as w:
        sig = w.add_signal("clock", ["wall_s"])
        tick, due = 0, time.monotonic()
        while True:
            t = time.monotonic()
            w.write_sample(sig, tick, t, [time.time()])
            os.pwrite(fd, PROGRESS.pack(tick, t), 0)
            tick += 1
            due += 1e-3
            time.sleep(max(0.0, due - time.monotonic()))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
