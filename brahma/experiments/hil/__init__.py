"""Chapter 5's HIL experiments (thesis §5.4-5.5, Fig. 5.7-5.27; spec §6, §7), H1-H4:
`brahma reproduce hil` calls `run(out)`; `run(out, HilConfig.fast())` is the tests' variant.

Every rig here is a diagram of `brahma.blocks` run by the executive; none defines a task.
    motor, h1h2     H1/H2: the motor and Appendix C servo blocks with the board blocks
    finger, h3h4    H3/H4: the production target (`brahma.hil.target.Target`), with the rig's
                    board set and hybrid coupling for the device in the loop
    rig             H3/H4 on the rig's processes (`brahma run`)
    device, device_replica, signals, common, plots, report
    chapter         the sections and `run`
"""

from brahma.experiments.hil.chapter import CONTROLLER_PERIOD_MS, HilConfig, run

__all__ = ["CONTROLLER_PERIOD_MS", "HilConfig", "run"]
