"""The driver lifecycle shared by every board (ros2_control's hardware_interface; the thesis's
S-function driver tasks, §5.4.1: read parameters, initialize the board, read/write every step,
release the board).

    unconfigured --configure--> configured --activate--> active
    active --deactivate / fault--> configured --release--> released (terminal)

`configure` may be repeated while configured (a new parameter set replaces the old one).
`release` from active deactivates first. Leaving `active` in any way puts the outputs in the
board's safe state (DAC: 0 V, DIO: outputs low).

A backend (simulated or real) implements the `_on_*` hooks and the board's hardware access; the
board ABCs (`DacBoard`, ...) hold the checks and conversions, so every backend behaves alike.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from enum import Enum
from types import MappingProxyType
from typing import Any, ClassVar

from brahma.io.errors import DriverConfigError, IoError, LifecycleError

IP_SLOTS = ("a", "b", "c", "d")  # the four Industry Pack sites of the MVME162 carrier (§5.3.5)


class LifecycleState(Enum):
    UNCONFIGURED = "unconfigured"
    CONFIGURED = "configured"
    ACTIVE = "active"
    RELEASED = "released"


class Driver(ABC):
    """A board driver with an explicit lifecycle.

    Subclasses declare `board` (a name for messages) and `param_defaults` (every accepted
    configuration key with its default), and check values in `_check_params`.
    """

    board: ClassVar[str] = "board"
    param_defaults: ClassVar[Mapping[str, Any]] = MappingProxyType({"slot": "a"})

    def __init__(self, name: str | None = None) -> None:
        self.name = name or self.board
        self._state = LifecycleState.UNCONFIGURED
        self._params: Mapping[str, Any] = MappingProxyType({})
        self.last_fault: str | None = None

    # -- lifecycle -------------------------------------------------------------------------------
    @property
    def state(self) -> LifecycleState:
        return self._state

    @property
    def params(self) -> Mapping[str, Any]:
        """The configuration in force (read-only): defaults overlaid with `configure`'s params."""
        return self._params

    def configure(self, params: Mapping[str, Any] | None = None) -> None:
        """Read the driver's parameters (thesis: "reads its parameters")."""
        self._require({LifecycleState.UNCONFIGURED, LifecycleState.CONFIGURED}, "configure")
        params = dict(params or {})
        unknown = sorted(set(params) - set(self.param_defaults))
        if unknown:
            raise DriverConfigError(
                f"{self.name}: unknown configuration key(s) {', '.join(map(repr, unknown))}; "
                f"expected some of: {', '.join(sorted(self.param_defaults))}")
        merged = {**self.param_defaults, **params}
        if merged["slot"] not in IP_SLOTS:
            raise DriverConfigError(f"{self.name}: slot must be one of {IP_SLOTS}, "
                                    f"got {merged['slot']!r}")
        checked = self._check_params(merged)
        self._on_configure(checked)
        self._params = MappingProxyType(checked)
        self._state = LifecycleState.CONFIGURED

    def activate(self) -> None:
        """Initialize the board (ports, registers, modes) and start its periodic read/write."""
        self._require({LifecycleState.CONFIGURED}, "activate")
        self._on_activate()
        self.last_fault = None
        self._state = LifecycleState.ACTIVE

    def deactivate(self) -> None:
        """Stop periodic I/O; outputs go to the safe state."""
        self._require({LifecycleState.ACTIVE}, "deactivate")
        self._leave_active()

    def fault(self, reason: str) -> None:
        """An external fault (watchdog, overrun, supervisor): outputs to the safe state and the
        driver back to configured; `activate` re-arms it. The reason stays in `last_fault`."""
        self._require({LifecycleState.ACTIVE}, "fault")
        self._leave_active()
        self.last_fault = reason

    def release(self) -> None:
        """Free the board; terminal. From active, deactivates first."""
        self._require({LifecycleState.UNCONFIGURED, LifecycleState.CONFIGURED,
                       LifecycleState.ACTIVE}, "release")
        if self._state is LifecycleState.ACTIVE:
            self._leave_active()
        self._on_release()
        self._state = LifecycleState.RELEASED

    # -- helpers for the board ABCs --------------------------------------------------------------
    def _require(self, allowed: set[LifecycleState], call: str) -> None:
        if self._state not in allowed:
            names = " or ".join(sorted(s.value for s in allowed))
            raise LifecycleError(f"{self.name}: {call}() needs state {names}, "
                                 f"but the driver is {self._state.value}")

    def _require_active(self, call: str) -> None:
        if self._state is not LifecycleState.ACTIVE:
            hint = " (call configure() and activate() first)" if self._state in (
                LifecycleState.UNCONFIGURED, LifecycleState.CONFIGURED) else ""
            raise LifecycleError(f"{self.name}: {call}() needs state active, "
                                 f"but the driver is {self._state.value}{hint}")

    def _reject_write(self, error: IoError) -> IoError:
        """A rejected write is a fault of that period: outputs go to the safe state (the board
        stays active, so the next valid write resumes) and the error is returned for raising."""
        self._apply_safe_state()
        self.last_fault = str(error)
        return error

    def _leave_active(self) -> None:
        self._apply_safe_state()
        self._on_deactivate()
        self._state = LifecycleState.CONFIGURED

    # -- hooks -----------------------------------------------------------------------------------
    def _check_params(self, params: dict[str, Any]) -> dict[str, Any]:
        """Validate (and normalize) the merged parameters; raise DriverConfigError."""
        return params

    def _on_configure(self, params: Mapping[str, Any]) -> None:  # noqa: B027 (optional hook)
        """Backend hook: apply a checked configuration."""

    def _on_activate(self) -> None:  # noqa: B027
        """Backend hook: initialize the hardware."""

    def _on_deactivate(self) -> None:  # noqa: B027
        """Backend hook: stop the hardware (after the safe state was applied)."""

    def _on_release(self) -> None:  # noqa: B027
        """Backend hook: free the hardware."""

    @abstractmethod
    def _apply_safe_state(self) -> None:
        """Put every output in its safe state (boards without outputs: nothing to do)."""
