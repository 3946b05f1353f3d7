"""One module per thesis chapter; each defines `run(out: ExperimentOutput) -> None`.

`brahma reproduce <chapter>` finds them by module name.
"""
