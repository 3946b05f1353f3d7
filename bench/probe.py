"""A native timing probe: what this machine allows, measured beside the rig (issue 12, item 1).

Two small C programs (bench/native/), compiled at first use with the system C compiler into a
temporary directory kept for the process's life:

- probe_periodic: clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) at a fixed rate, wake-up
  latency (actual wake - scheduled release) of every period; optional SCHED_FIFO + mlockall;
- probe_udp: a UDP ping-pong between two processes on 127.0.0.1, the client sending every
  period (or, closed loop, as soon as the reply is back): round-trip time and losses.

    from probe import run_periodic, start_pingpong
    job = start_pingpong(250, 10)        # in the background, beside the rig
    ...                                  # the rig's run
    print(job.result().p99_us)

Each result carries the window's load average and CPU steal (/proc/stat), so a figure is read
against what the machine itself did at the time.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from brahma.rt.machine import cpu_times

NATIVE = Path(__file__).resolve().parent / "native"
PROGRAMS = {"probe_periodic": ("probe_periodic.c", "probe_common.c"),
            "probe_udp": ("probe_udp.c", "probe_common.c")}
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra")
DEADLINES_MS = (1.0, 4.0, 8.0)
_built: dict[str, Path] = {}


class ProbeError(RuntimeError):
    """The probe could not be built or run."""


def compiler() -> str | None:
    """The C compiler to use: $CC, else cc, else gcc (None if there is none)."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return name
    return None


def compile_probe() -> dict[str, Path]:
    """Build both programs once per process (temporary directory); their paths by name."""
    if _built:
        return _built
    cc = compiler()
    if cc is None:
        raise ProbeError("no C compiler found ($CC, cc or gcc): install one (e.g. apt-get "
                         "install gcc) to build the native probe")
    out = Path(tempfile.mkdtemp(prefix="brahma_probe_"))
    atexit.register(shutil.rmtree, out, ignore_errors=True)
    built = {}
    for name, sources in PROGRAMS.items():
        cmd = [cc, *CFLAGS, "-o", str(out / name), *(str(NATIVE / s) for s in sources), "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise ProbeError(f"compiling {name} failed ({' '.join(cmd)}):\n{done.stderr}")
        built[name] = out / name
    _built.update(built)
    return _built


@dataclass(frozen=True)
class ProbeResult:
    """One probe run: samples (us: wake-up latency or round-trip time) and their window."""

    kind: str  # "periodic", "pingpong" or "closed"
    rate_hz: float  # requested rate (closed loop: 0, as fast as the replies come)
    window_s: float  # wall time of the run
    samples_us: np.ndarray  # in the order measured
    p50_us: float
    p99_us: float
    p999_us: float
    max_us: float
    late: dict[float, int]  # deadline (ms) -> samples above it
    attempts: int  # periods (periodic) or exchanges tried (ping-pong)
    lost: int = 0  # ping-pong: no reply within the timeout
    load_avg: float = 0.0  # 1-minute load average at the end of the window
    steal_pct: float = 0.0  # CPU steal over the window, % of all CPU time
    notes: tuple[str, ...] = ()  # real-time settings applied or refused, ...
    extra: dict[str, int] = field(default_factory=dict)  # other counters (sent, stale)

    def late_per_min(self, deadline_ms: float) -> float:
        """Samples later than `deadline_ms` per minute of window."""
        return self.late[deadline_ms] * 60.0 / max(self.window_s, 1e-9)


def _check(rate_hz: float, seconds: float) -> None:
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    if not seconds > 0:
        raise ValueError(f"seconds must be > 0, got {seconds}")


def _deadline_arg(deadlines_ms: tuple[float, ...]) -> list[str]:
    if not deadlines_ms or any(not d > 0 for d in deadlines_ms):
        raise ValueError(f"deadlines_ms must be > 0, got {deadlines_ms}")
    return ["--deadlines-ms", ",".join(f"{d:g}" for d in deadlines_ms)]


class ProbeJob:
    """A probe running in the background; `result()` waits for it and parses its output."""

    def __init__(self, kind: str, rate_hz: float, cmd: list[str], deadlines_ms: tuple[float, ...],
                 server: subprocess.Popen | None = None) -> None:
        self.kind, self.rate_hz, self.deadlines_ms = kind, rate_hz, deadlines_ms
        self._dir = Path(tempfile.mkdtemp(prefix="brahma_probe_run_"))
        self._raw = self._dir / "samples.bin"
        self._server = server
        self._result: ProbeResult | None = None
        self._steal0, self._t0 = cpu_times(), time.monotonic()
        self._proc = subprocess.Popen([*cmd, "--raw", str(self._raw)], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
        # the window ends when the program does, not when result() is called
        self._waiter = threading.Thread(target=self._wait, daemon=True)
        self._waiter.start()

    def _wait(self) -> None:
        self._out, self._err = self._proc.communicate()
        self._window = time.monotonic() - self._t0
        self._steal1, self._load = cpu_times(), os.getloadavg()[0]
        self._stop_server()

    def result(self, timeout: float | None = None) -> ProbeResult:
        """The run's figures, once the program is done (ProbeError if it failed)."""
        if self._result is not None:
            return self._result
        self._waiter.join(timeout)
        if self._waiter.is_alive():
            raise ProbeError(f"{self.kind} probe still running after {timeout} s")
        try:
            if self._proc.returncode != 0:
                raise ProbeError(f"{self.kind} probe exited {self._proc.returncode}: "
                                 f"{self._err.strip()}")
            samples = np.fromfile(self._raw, dtype=np.int64) * 1e-3
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)
        values: dict[str, int] = {}
        late_ns: dict[int, int] = {}
        notes = []
        for line in self._out.splitlines():
            key, _, rest = line.partition(" ")
            if key == "note":
                notes.append(rest)
            elif key == "late_ns":
                d_ns, count = rest.split()
                late_ns[int(d_ns)] = int(count)
            else:
                values[key] = int(float(rest))
        total = max(1, self._steal1[1] - self._steal0[1])

        def us(key: str) -> float:
            return values.get(key, 0) * 1e-3

        self._result = ProbeResult(
            kind=self.kind, rate_hz=self.rate_hz, window_s=self._window, samples_us=samples,
            p50_us=us("p50_ns"), p99_us=us("p99_ns"), p999_us=us("p999_ns"),
            max_us=us("max_ns"), late={d: late_ns[round(d * 1e6)] for d in self.deadlines_ms},
            attempts=values.get("attempts", values.get("count", 0)), lost=values.get("lost", 0),
            load_avg=self._load, steal_pct=100.0 * (self._steal1[0] - self._steal0[0]) / total,
            notes=tuple(notes),
            extra={k: values[k] for k in ("sent", "stale") if k in values})
        return self._result

    def _stop_server(self) -> None:
        if self._server is None:
            return
        try:
            self._server.wait(timeout=2)  # the client's stop datagram ends it
        except subprocess.TimeoutExpired:
            self._server.kill()
            self._server.wait()


def start_periodic(rate_hz: float = 1000.0, seconds: float = 10.0, fifo: int | None = None,
                   deadlines_ms: tuple[float, ...] = DEADLINES_MS) -> ProbeJob:
    """Start the periodic wake-up probe; `fifo`: SCHED_FIFO priority (+ mlockall), if allowed."""
    _check(rate_hz, seconds)
    if fifo is not None and not 1 <= fifo <= 99:
        raise ValueError(f"fifo must be a SCHED_FIFO priority in 1..99 or None, got {fifo}")
    cmd = [str(compile_probe()["probe_periodic"]), "--rate", repr(float(rate_hz)),
           "--seconds", repr(float(seconds)), *_deadline_arg(deadlines_ms)]
    if fifo is not None:
        cmd += ["--fifo", str(fifo), "--mlock"]
    return ProbeJob("periodic", rate_hz, cmd, deadlines_ms)


def start_pingpong(rate_hz: float = 250.0, seconds: float = 10.0, closed: bool = False,
                   timeout_ms: float = 100.0,
                   deadlines_ms: tuple[float, ...] = DEADLINES_MS) -> ProbeJob:
    """Start the UDP ping-pong (server + client processes); `closed`: back to back."""
    _check(rate_hz, seconds)
    if not timeout_ms > 0:
        raise ValueError(f"timeout_ms must be > 0, got {timeout_ms}")
    exe = str(compile_probe()["probe_udp"])
    deadline_arg = _deadline_arg(deadlines_ms)
    server = subprocess.Popen([exe, "server"], stdout=subprocess.PIPE, text=True)
    line = server.stdout.readline() if server.stdout else ""
    if not line.startswith("port "):
        server.kill()
        server.wait()
        raise ProbeError(f"UDP probe server did not start (said {line!r})")
    cmd = [exe, "client", "--port", line.split()[1], "--rate", repr(float(rate_hz)),
           "--seconds", repr(float(seconds)), "--timeout-ms", repr(float(timeout_ms)),
           *deadline_arg]
    if closed:
        cmd.append("--closed")
    return ProbeJob("closed" if closed else "pingpong", 0.0 if closed else rate_hz, cmd,
                    deadlines_ms, server=server)


def run_periodic(rate_hz: float = 1000.0, seconds: float = 10.0, fifo: int | None = None,
                 deadlines_ms: tuple[float, ...] = DEADLINES_MS) -> ProbeResult:
    """The periodic probe, run to the end (see start_periodic)."""
    return start_periodic(rate_hz, seconds, fifo, deadlines_ms).result()


def run_pingpong(rate_hz: float = 250.0, seconds: float = 10.0, closed: bool = False,
                 timeout_ms: float = 100.0,
                 deadlines_ms: tuple[float, ...] = DEADLINES_MS) -> ProbeResult:
    """The UDP ping-pong, run to the end (see start_pingpong)."""
    return start_pingpong(rate_hz, seconds, closed, timeout_ms, deadlines_ms).result()


def fifo_applied(r: ProbeResult) -> bool:
    """Whether SCHED_FIFO was asked for and granted."""
    return any(n.startswith("SCHED_FIFO") and "failed" not in n for n in r.notes)


def table(rows: list[tuple[str, ProbeResult]]) -> str:
    """A text table of probe results, one row each (latencies in us)."""
    deadlines = sorted({d for _, r in rows for d in r.late})
    late_head = "".join(f"{f'>{d:g}ms':>7}" for d in deadlines)
    lines = [f"{'probe':34}{'n':>8}{'p50':>9}{'p99':>9}{'p99.9':>9}{'max':>9}{late_head}"
             f"{'lost':>6}{'load':>6}{'steal':>7}"]
    for label, r in rows:
        late = "".join(f"{r.late.get(d, 0):>7}" for d in deadlines)
        lost = f"{r.lost:>6}" if r.kind != "periodic" else f"{'-':>6}"
        lines.append(f"{label:34}{len(r.samples_us):>8}{r.p50_us:>9.0f}{r.p99_us:>9.0f}"
                     f"{r.p999_us:>9.0f}{r.max_us:>9.0f}{late}{lost}{r.load_avg:>6.2f}"
                     f"{r.steal_pct:>6.1f}%")
    return "\n".join(lines)
