"""One module or package per thesis chapter; each defines `run(out: ExperimentOutput) -> None`.

`brahma reproduce <chapter>` finds them by name (`control` and `hil` are packages of short
modules, one job each). Their rigs are the project's: diagrams of `brahma.blocks` and the
production target, never tasks or an executive of their own (tests/experiments).
"""
