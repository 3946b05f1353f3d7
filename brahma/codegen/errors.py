"""The code generator's errors."""

from __future__ import annotations

from brahma.errors import BrahmaError


class CodegenError(BrahmaError):
    """A model the generator cannot express in C (named in the message)."""


class CompilerNotFoundError(CodegenError):
    """No C compiler on this machine: the message names what was looked for."""


class BuildError(CodegenError):
    """The C compiler rejected the generated sources (its diagnostics in the message)."""
