"""docs/architecture.md's worked example: the low-pass block shown there is the code, it filters
as its equation says, and one line of a rig file runs it in `brahma run` (real processes)."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import numpy as np
import pytest
from helpers.blocks import BlockHarness

from brahma.blocks.filters import LowPass
from brahma.errors import ConfigError
from brahma.hil.rig import RIGS_DIR, load_rig
from brahma.hil.scenario import scenario_for
from brahma.hil.target import Target, TargetOptions
from brahma.host.cli import main
from brahma.logs import read_log
from brahma.rt import ParamServer, RtSettings

ROOT = Path(__file__).resolve().parents[2]
LINE = 'blocks = [{kind = "lowpass", input = "controller.measured_angle", tau_s = 0.02}]'


def test_the_document_shows_the_blocks_code_and_the_rig_line():
    doc = (ROOT / "docs" / "architecture.md").read_text()
    python = re.search(r"```python\n(.*?)```", doc, re.S).group(1)
    assert python.strip() == inspect.getsource(LowPass).strip()
    assert len(python.strip().splitlines()) <= 35
    assert LINE in doc


def test_the_low_pass_follows_its_discrete_equation():
    params = ParamServer()
    block = LowPass("lp", ("a", "b"), "rad", divisor=4, tau_s=0.01)
    for p in block.params:
        params.declare(p.name, p.spec, p.initial)
    h = BlockHarness(block, params, 1e-3)  # Ts = 4 ms
    h.step(0, [0.0, 1.0])
    assert h.y[0].tolist() == [0.0, 1.0]  # starts at its input
    a = 1.0 - np.exp(-0.004 / 0.01)
    expected = np.array([0.0, 1.0])
    for k in range(1, 30):
        h.step(4 * k, [1.0, 1.0])
        expected += a * (1.0 - expected)
        assert np.allclose(h.y[0], expected, rtol=0, atol=1e-15)
    assert abs(h.y[0][0] - (1.0 - (1.0 - a) ** 29)) < 1e-12


def rig_with_the_line(directory: Path) -> Path:
    text = (RIGS_DIR / "classical.toml").read_text()
    text = text.replace('name = "classical"\n', f'name = "classical_lowpass"\n{LINE}\n')
    path = directory / "classical_lowpass.toml"
    path.write_text(text)
    return path


def test_a_bad_block_entry_is_refused_naming_it(tmp_path):
    rig = rig_with_the_line(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text(rig.read_text().replace("tau_s = 0.02", "tau = 0.02"))
    with pytest.raises(ConfigError, match=r"blocks\[0\]: unknown key\(s\) \['tau'\]"):
        load_rig(bad)
    bad.write_text(rig.read_text().replace("measured_angle", "measured"))
    sc = scenario_for(load_rig(bad))
    with pytest.raises(ConfigError, match=r"blocks\[0\] \(lowpass 'lowpass'\).*no output "
                                          r"'measured'.*measured_angle"):
        Target(sc, TargetOptions(realtime=False, rt=RtSettings.none()))


def test_one_rig_line_runs_the_block_in_brahma_run(tmp_path, capsys):
    rig = rig_with_the_line(tmp_path)
    out = tmp_path / "run"
    code = main(["run", "--rig", str(rig), "--duration", "2", "--no-rt", "--degrade",
                 "--afap", "--headless", "--out", str(out), "--token", "lowpass-test"])
    err = capsys.readouterr().err
    assert code == 0, err[-3000:]
    log = read_log(out / "target.mcap")
    assert log.metadata["taps"]["lowpass.y"]["unit"] == "rad"
    assert [(c.version, c.value) for c in log.params if c.name == "lowpass.tau_s"] == [(0, 0.02)]
    y, m = log.signals["lowpass.y"], log.signals["measured_angle"]
    assert y.ticks.size > 400 and np.array_equal(y.ticks, m.ticks)  # every controller tick
    # the logged output is the filter of the logged input (Ts 4 ms, tau 20 ms)
    a = 1.0 - np.exp(-0.004 / 0.02)
    ref = np.empty_like(m.values)
    ref[0] = m.values[0]
    for k in range(1, len(ref)):
        ref[k] = ref[k - 1] + a * (m.values[k] - ref[k - 1])
    assert np.allclose(y.values, ref, rtol=0, atol=1e-12)
    assert np.max(np.abs(y.values - m.values)) > 0.01  # it does filter: the step lags
