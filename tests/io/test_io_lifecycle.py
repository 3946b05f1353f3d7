"""The driver lifecycle and its misuse errors, the same for every board."""

import numpy as np
import pytest

from brahma.errors import BrahmaError, ConfigError
from brahma.io import (
    DacBoard,
    DriverConfigError,
    IoError,
    LifecycleError,
    LifecycleState,
)
from brahma.io.encoder import EncoderModel
from brahma.io.sim import SimIp220, SimIp320, SimIpQuadrature, SimMvip341

ENCODER = EncoderModel(counts_per_turn=500, quadrature=4, gear_ratio=19.0)
BOARDS = {
    "ip220": SimIp220,
    "ip320": SimIp320,
    "mvip341": SimMvip341,
    "quadrature": lambda: SimIpQuadrature(ENCODER),
}
READS = {  # the periodic call of each board
    "ip220": lambda b: b.write(np.zeros(16)),
    "ip320": lambda b: b.read(),
    "mvip341": lambda b: b.read(),
    "quadrature": lambda b: b.read(),
}


@pytest.fixture(params=sorted(BOARDS))
def kind(request):
    return request.param


def test_errors_belong_to_the_project():
    assert issubclass(IoError, BrahmaError)
    assert issubclass(DriverConfigError, ConfigError)


def test_happy_path(kind):
    board = BOARDS[kind]()
    assert board.state is LifecycleState.UNCONFIGURED
    board.configure({"slot": "b"})
    assert board.state is LifecycleState.CONFIGURED and board.params["slot"] == "b"
    board.activate()
    assert board.state is LifecycleState.ACTIVE
    READS[kind](board)
    board.deactivate()
    assert board.state is LifecycleState.CONFIGURED
    board.activate()  # re-activation is allowed
    READS[kind](board)
    board.deactivate()
    board.release()
    assert board.state is LifecycleState.RELEASED


def test_periodic_io_needs_active(kind):
    board = BOARDS[kind]()
    with pytest.raises(LifecycleError, match="unconfigured"):
        READS[kind](board)
    board.configure()
    with pytest.raises(LifecycleError, match=r"activate\(\) first"):
        READS[kind](board)
    board.activate()
    board.deactivate()
    with pytest.raises(LifecycleError, match="configured"):
        READS[kind](board)


def test_wrong_transitions(kind):
    board = BOARDS[kind]()
    with pytest.raises(LifecycleError, match=r"activate\(\) needs state configured"):
        board.activate()
    with pytest.raises(LifecycleError):
        board.deactivate()
    board.configure()
    board.configure()  # a new parameter set while configured is fine
    board.activate()
    with pytest.raises(LifecycleError):
        board.activate()
    with pytest.raises(LifecycleError, match=r"configure\(\) needs state"):
        board.configure()


def test_released_is_terminal(kind):
    board = BOARDS[kind]()
    board.configure()
    board.activate()
    board.release()  # from active: deactivates first
    for call in (board.configure, board.activate, board.deactivate, board.release):
        with pytest.raises(LifecycleError, match="released"):
            call()
    with pytest.raises(LifecycleError):
        READS[kind](board)


def test_unknown_configuration_key_names_it(kind):
    board = BOARDS[kind]()
    with pytest.raises(DriverConfigError, match=r"'gain_typo'.*expected some of: .*slot"):
        board.configure({"gain_typo": 2})
    assert board.state is LifecycleState.UNCONFIGURED


def test_bad_slot(kind):
    with pytest.raises(DriverConfigError, match="slot must be one of"):
        BOARDS[kind]().configure({"slot": "e"})


def test_fault_puts_outputs_safe_and_needs_reactivation():
    dac = SimIp220()
    dac.configure()
    dac.activate()
    dac.write(5.0, channels=3)
    dac.fault("watchdog expired")
    assert dac.state is LifecycleState.CONFIGURED
    assert dac.last_fault == "watchdog expired"
    assert np.all(dac.output_codes() == 2048)
    with pytest.raises(LifecycleError):
        dac.write(1.0, channels=0)
    dac.activate()
    assert dac.last_fault is None


def test_board_abcs_are_abstract():
    with pytest.raises(TypeError):
        DacBoard()  # type: ignore[abstract]


class _RecordingDac(DacBoard):
    """Another backend: it must get exactly the same checks and conversions."""

    def __init__(self):
        super().__init__("rec")
        self.calls = []

    def _write_hw(self, channels, codes):
        self.calls.append((channels.tolist(), codes.tolist()))


def test_a_second_backend_sees_only_checked_codes():
    dac = _RecordingDac()
    dac.configure()
    dac.activate()
    dac.write([1.0, 20.0], channels=[0, 15])
    assert dac.calls[-1] == ([0, 15], [2253, 4095])
    with pytest.raises(IoError):
        dac.write(1.0, channels=16)
    assert dac.calls[-1] == (list(range(16)), [2048] * 16)  # rejected write -> safe state
