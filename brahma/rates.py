"""The thesis rig's rates, declared once for every layer (a rig file's [rates] overrides them for
its run): the plant and the boards at 1 kHz (spec §5.3), the servo every 4th base tick, 250 Hz,
Ts = 4 ms (Appendix C's generated code)."""

from __future__ import annotations

BASE_RATE_HZ = 1000.0
CONTROLLER_DIVISOR = 4
BASE_PERIOD_S = 1.0 / BASE_RATE_HZ
CONTROLLER_PERIOD_S = CONTROLLER_DIVISOR / BASE_RATE_HZ  # Ts
DEVICE_SUBSTEP_S = 1e-4  # a simulated device motor's integration sub-step (10 per base tick)
