"""`NamedThread`: a thread that carries its Python name to the OS, so `top -H`, `ps -L` and
/proc/<pid>/task/*/comm tell the loop, the log writer and the link's callbacks apart (Python
leaves every thread named after the interpreter). Linux keeps 15 bytes of it (PR_SET_NAME)."""

from __future__ import annotations

import ctypes
import threading

from brahma.rt.rtsetup import load_libc

_PR_SET_NAME = 15
OS_NAME_BYTES = 15


def set_os_thread_name(name: str) -> bool:
    """Name the calling thread at the OS level; False where that is not possible."""
    libc = load_libc()
    if libc is None:
        return False
    raw = name.encode("utf-8", "replace")[:OS_NAME_BYTES]
    return libc.prctl(_PR_SET_NAME, ctypes.c_char_p(raw), 0, 0, 0) == 0


class NamedThread(threading.Thread):
    """`threading.Thread` whose OS name is its `name` while it runs."""

    def run(self) -> None:
        set_os_thread_name(self.name)
        super().run()
