"""NamedThread: the OS sees the thread's Python name (truncated to 15 bytes)."""

import threading
from pathlib import Path

from brahma.rt.threads import NamedThread


def _comm(native_id: int) -> str:
    return Path(f"/proc/self/task/{native_id}/comm").read_text().strip()


def test_the_os_sees_the_name():
    seen: dict[str, str] = {}
    done = threading.Event()

    def body() -> None:
        seen["comm"] = _comm(threading.get_native_id())
        done.set()

    for name, expected in (("log pump", "log pump"),
                           ("RunLogWriter(target.mcap)", "RunLogWriter(ta")):
        t = NamedThread(target=body, name=name, daemon=True)
        t.start()
        t.join(10)
        assert done.is_set() and seen["comm"] == expected
        done.clear()


def test_a_plain_thread_keeps_the_interpreter_name():
    """What NamedThread fixes: Python does not name its threads for the OS."""
    seen = {}
    t = threading.Thread(target=lambda: seen.setdefault("c", _comm(threading.get_native_id())),
                         name="plain")
    t.start()
    t.join(10)
    assert seen["c"] != "plain"
