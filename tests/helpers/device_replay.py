"""A device model stepped in the test's own process, as a device node steps it in lockstep:
what the node's replies to a course of DAC codes must be."""

from brahma.io.counter import to_signed
from brahma.io.sim import bench_motor as dm


def replies_for(model: dm.DeviceModel, state: dm.DeviceState, codes: list[int],
                period_s: float) -> list[tuple[int, int]]:
    """(signed count, ADC code) after each frame of `codes`, from the node's initial `state`
    (which this advances): the node reads its sensors once at start (noise drawn), then per
    frame latches the code, advances one period and reads them."""
    dm.read_counts(model, state), dm.read_current_code(model, state)  # the node's first reading
    out = []
    for c in codes:
        dm.set_dac_code(model, state, c)
        dm.advance(model, state, period_s)
        out.append((int(to_signed(dm.read_counts(model, state))),
                    dm.read_current_code(model, state)))
    return out
