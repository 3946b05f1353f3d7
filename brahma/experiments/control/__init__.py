"""Chapter 4 (§4.3-4.7, Fig. 4.3-4.23) and the Appendix C servo run (Fig. 5.9-5.10):
`brahma reproduce control` calls `run(out)`.

    setup       the 3-finger model, its linearization, the gains, the scenario table
    sim         closed-loop runs: nonlinear (BDF), discrete servo, exact linear
    metrics     settling, lag, agreement; the lag-chain explanation of the settling gap
    appendix_c  the single-motor servo of Appendix C on the motor and on one finger joint
    lqr         LQR against eigenstructure assignment
    plots, report
    chapter     the sections and `run`
"""

from brahma.experiments.control.chapter import run

__all__ = ["run"]
