"""One module per CLI subcommand; each defines `register(subparsers)`.

`register` adds a parser and sets `func=handler`; `handler(args) -> int` returns the exit code.
The CLI discovers the modules here, so adding a command never edits a shared file.

Every `brahma` call imports all of these modules and runs every `register`, so they stay cheap:
the libraries a command needs (NumPy, SciPy, Pinocchio, Zenoh, Starlette, ...) are imported in
its handler, and a constant that a parser shows (choices, a default) is imported from the small
standard-library-only module its heavy owner takes it from (e.g. `brahma.model.choices` for
`brahma.model.plant.COUPLINGS`; tests/host/test_cli_imports.py checks it; bench/bench_cli.py
times the start-up).
"""
