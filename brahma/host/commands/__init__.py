"""One module per CLI subcommand; each defines `register(subparsers)`.

`register` adds a parser and sets `func=handler`; `handler(args) -> int` returns the exit code.
The CLI discovers the modules here, so adding a command never edits a shared file.
"""
