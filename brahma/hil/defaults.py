"""The rig's shared defaults, declared once and without heavy imports (the command-line parsers
show them): the thesis rig's rates, the link's node ids and the safety limits. A rig file sets
its own rates ([rates]) and watchdog ([link]); these are what holds without one."""

from __future__ import annotations

from brahma.rates import (  # noqa: F401  (the rig's rates are the thesis's)
    BASE_PERIOD_S,
    BASE_RATE_HZ,
    CONTROLLER_DIVISOR,
    CONTROLLER_PERIOD_S,
    DEVICE_SUBSTEP_S,
)

WATCHDOG_PERIODS = 2  # controller periods without a command before 0 V (rig [link])
# stop policy: the run halts after this many more periods without a command (rig [link]
# halt_periods). 5 periods, 20 ms: this 2-core VM's native 1 kHz loop was woken more than 8 ms
# late in 5 of 6 one-minute windows, but a stall beyond 28 ms (W + N) was not seen (issue 12)
HALT_PERIODS = 5
MAX_LAG_S = 0.1  # a tick this far behind real time: 0 V (`watchdog.LagGuard`)
FIRST_COMMAND_S = 2.0  # the watchdog's allowance for the controller node's first command
STALE_AFTER = 50  # reads (and base periods) without a device sample: a stale stream
ACTIVATE_TIMEOUT_S = 10.0  # a device board's wait for its node's first sample (activate)
SYNC_TIMEOUT_S = 0.01  # lockstep in real time: a read's wait for the reply to its DAC frame
OFFLINE_SYNC_TIMEOUT_S = 1.0  # the same in a run as fast as possible (no deadline to keep)
STATUS_EVERY_S = 2.0  # a running target's status line on stderr this often
READY_TIMEOUT_S = 60.0  # how long a node may take to come up (READY)
STOP_GRACE_S = 5.0  # between the steps of a node's stop (its end, SIGINT, SIGTERM, SIGKILL)

TARGET_ID, CONTROLLER_ID, DEVICE_ID_BASE = 1, 2, 16  # link node ids (`rig.node_ids`)
DEVICE_MODES = ("free", "lockstep")  # a device node's clock (`brahma.hil.device_board`)
TOKEN_ENV = "BRAHMA_TOKEN"  # the environment variable an External Mode client reads its token
