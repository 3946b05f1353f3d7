"""Real-time buffers are resident when made, so the loop never page-faults them in."""

import numpy as np

from brahma.rt.memory import prefaulted_zeros


def rss_bytes() -> int:
    with open("/proc/self/status") as fh:
        line = next(x for x in fh if x.startswith("VmRSS:"))
    return int(line.split()[1]) * 1024


def test_prefaulted_buffers_are_resident_and_zero():
    n = 64 << 20  # 64 MiB
    before = rss_bytes()
    lazy = np.zeros(n, dtype=np.uint8)
    after_lazy = rss_bytes()
    eager = prefaulted_zeros(n, np.uint8)
    after_eager = rss_bytes()
    assert after_lazy - before < n // 4  # np.zeros: zero pages, not yet backed
    assert after_eager - after_lazy > n * 3 // 4  # every page touched at creation
    assert not eager.any() and eager.dtype == np.uint8 and lazy.shape == eager.shape
