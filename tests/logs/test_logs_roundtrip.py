"""Run logs: exact round trip through both readers, truncation at every byte, argument errors,
drops, CSV export and the `brahma log` command."""

import csv
import io
import json
import struct
import time

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from brahma.host.cli import main
from brahma.logs import LogError, RunLogWriter, export_csv, read_log, read_signals

RNG = np.random.default_rng(7)
THETA = RNG.standard_normal((300, 3)) * 1e3
THETA[5] = [np.nan, np.inf, -0.0]  # a log records what happened, non-finite included


def write_reference(path, **kw):
    with RunLogWriter(path, {"rig": "sil", "Ts": 0.004, "gains": [9.9, 1.34]}, **kw) as w:
        theta = w.add_signal("plant/theta", ["theta3", "theta4", "theta5"])
        w.add_signal("u", 1)
        for i in range(300):
            assert w.write_sample(theta, i, i * 1e-3, THETA[i])
            if i % 3 == 0:
                w.write_sample("u", 10 * i, i * 1e-3, -0.5 * i)
            if i == 150:
                w.write_param("K", 2, i, [[1.0, 2.0]], t=0.15)
                w.write_timing({"task": "control", "p99_us": 12.5, "overruns": 0})
        w.write_param("on_off", 3, 299, True)
    return path


def test_round_trip_is_exact(tmp_path):
    log = read_log(write_reference(tmp_path / "run.mcap"))
    assert log.complete and log.end["samples_written"] == 400 and log.end["samples_dropped"] == 0
    assert log.metadata == {"rig": "sil", "Ts": 0.004, "gains": [9.9, 1.34]}
    assert log.fields == {"plant/theta": ("theta3", "theta4", "theta5"), "u": ("v0",)}
    theta = log.signals["plant/theta"]
    assert theta.ticks.tolist() == list(range(300))
    assert np.array_equal(theta.t, np.arange(300) * 1e-3)
    assert np.array_equal(theta.values, THETA, equal_nan=True)
    assert np.signbit(theta.values[5, 2])
    u = log.signals["u"]
    assert u.ticks.tolist() == list(range(0, 3000, 30))
    assert np.array_equal(u.values[:, 0], -0.5 * np.arange(0, 300, 3))
    assert [(p.name, p.version, p.tick, p.t, p.value) for p in log.params] == [
        ("K", 2, 150, 0.15, [[1.0, 2.0]]), ("on_off", 3, 299, None, True)]
    assert log.timing == [{"task": "control", "p99_us": 12.5, "overruns": 0}]


def test_mcap_library_reads_the_same(tmp_path):
    path = write_reference(tmp_path / "run.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        topics = {c.topic: c for c in reader.get_summary().channels.values()}
        rows = [struct.unpack("<qd3d", m.data) for _, c, m in
                reader.iter_messages(topics=["/signal/plant/theta"])]
    assert topics["/signal/plant/theta"].message_encoding == "ros1"
    assert json.loads(topics["/signal/plant/theta"].metadata["fields"]) == [
        "theta3", "theta4", "theta5"]
    assert [r[0] for r in rows] == list(range(300))
    assert np.array_equal(np.array([r[2:] for r in rows]), THETA, equal_nan=True)


def test_schema_describes_the_layout(tmp_path):
    path = write_reference(tmp_path / "run.mcap")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    s = by_topic["/signal/plant/theta"]
    assert s.encoding == "ros1msg"
    fields = [line.split() for line in s.data.decode().splitlines()
              if line and not line.startswith("#")]
    assert fields == [["int64", "tick"], ["float64", "t"], ["float64", "theta3"],
                      ["float64", "theta4"], ["float64", "theta5"]]
    assert by_topic["/params"].encoding == "jsonschema"


def test_every_truncation_reads_a_prefix(tmp_path):
    """A crash can cut the file anywhere: both readers must return a prefix of the data."""
    path = tmp_path / "run.mcap"
    with RunLogWriter(path, flush_interval_s=1e-4) as w:
        sig = w.add_signal("x", 2)
        for i in range(40):
            w.write_sample(sig, i, i * 0.1, [i, -i])
            time.sleep(5e-4)  # let the writer flush, so the file has many chunks
    data = path.read_bytes()
    full = read_signals(path)["x"].ticks
    cut_file = tmp_path / "cut.mcap"
    seen = []
    cuts = np.unique(np.r_[np.arange(8, 200), RNG.integers(8, len(data), 250)])
    for cut in cuts:
        cut_file.write_bytes(data[:cut])
        log = read_log(cut_file)
        ticks = log.signals["x"].ticks if "x" in log.signals else np.array([], dtype=np.int64)
        assert np.array_equal(ticks, full[: ticks.size])
        assert not log.complete
        lib = []
        try:
            for _, ch, m in NonSeekingReader(io.BytesIO(data[:cut])).iter_messages(
                    log_time_order=False):
                if ch.topic == "/signal/x":
                    lib.append(struct.unpack_from("<q", m.data)[0])
        except Exception as exc:  # the library raises at the cut (no footer)
            assert type(exc).__name__ in ("EndOfFile", "error", "ZstdError", "McapError")
        assert lib == ticks.tolist()
        seen.append(ticks.size)
    assert sorted(seen) == seen and len(set(seen)) > 10  # the cuts went through many chunks


@pytest.mark.parametrize(("name", "fields", "match"), [
    ("/x", 1, "signal name"), ("x y", 1, "signal name"), ("x", [], "at least one"),
    ("x", ["a[0]"], "field name"), ("x", ["t"], "field name"), ("x", ["a", "a"], "repeated"),
])
def test_bad_signal_definitions(tmp_path, name, fields, match):
    with RunLogWriter(tmp_path / "r.mcap") as w, pytest.raises(LogError, match=match):
        w.add_signal(name, fields)


def test_bad_writes(tmp_path):
    with RunLogWriter(tmp_path / "r.mcap") as w:
        sig = w.add_signal("x", ["a", "b"])
        with pytest.raises(LogError, match=r"expected 2 values"):
            w.write_sample(sig, 0, 0.0, [1.0])
        with pytest.raises(LogError, match="unknown signal 'y'"):
            w.write_sample("y", 0, 0.0, [1.0, 2.0])
        with pytest.raises(LogError, match="tick must be an int64"):
            w.write_sample(sig, 1.5, 0.0, [1.0, 2.0])
        with pytest.raises(LogError, match="already registered"):
            w.add_signal("x", 1)
        with pytest.raises(LogError, match="JSON"):
            w.write_param("k", 1, 0, object())
        with pytest.raises(LogError, match="JSON"):
            w.write_param("k", 1, 0, float("nan"))
        with pytest.raises(LogError, match="version must be an int"):
            w.write_param("k", "1", 0, 1.0)
    with pytest.raises(LogError, match="closed"):
        w.write_sample(sig, 0, 0.0, [1.0, 2.0])
    assert read_log(tmp_path / "r.mcap").signals["x"].ticks.size == 0


def test_drops_are_counted_and_consistent(tmp_path):
    path = tmp_path / "r.mcap"
    kept = []
    with RunLogWriter(path, max_pending=1) as w:
        sig = w.add_signal("x", 1)
        for i in range(20_000):
            if w.write_sample(sig, i, 0.0, i):
                kept.append(i)
    log = read_log(path)
    assert w.dropped > 0 and w.dropped + len(kept) == 20_000
    assert log.signals["x"].ticks.tolist() == kept
    assert log.end == {**log.end, "samples_written": len(kept), "samples_dropped": w.dropped}


def test_block_overflow_keeps_everything(tmp_path):
    path = tmp_path / "r.mcap"
    with RunLogWriter(path, max_pending=1, overflow="block") as w:
        sig = w.add_signal("x", 1)
        assert all(w.write_sample(sig, i, 0.0, i) for i in range(3000))
    assert w.dropped == 0
    assert read_log(path).signals["x"].ticks.tolist() == list(range(3000))


@pytest.mark.parametrize(("kw", "match"), [
    ({"max_pending": 0}, "max_pending"), ({"overflow": "wait"}, "overflow"),
    ({"compression": "gzip"}, "compression"), ({"flush_interval_s": 0}, "flush_interval_s"),
])
def test_bad_writer_options(tmp_path, kw, match):
    with pytest.raises(LogError, match=match):
        RunLogWriter(tmp_path / "r.mcap", **kw)


def test_unwritable_path(tmp_path):
    with pytest.raises(LogError, match="cannot create run log"):
        RunLogWriter(tmp_path / "no_such_dir" / "r.mcap")


def test_export_csv_round_trips(tmp_path):
    path = write_reference(tmp_path / "run.mcap")
    paths = export_csv(path, tmp_path / "out")
    names = sorted(p.relative_to(tmp_path / "out").as_posix() for p in paths)
    assert names == ["metadata.json", "params.csv", "signals/plant.theta.csv", "signals/u.csv",
                     "timing.csv"]
    table = np.genfromtxt(tmp_path / "out/signals/plant.theta.csv", delimiter=",", names=True)
    assert table.dtype.names == ("tick", "t", "theta3", "theta4", "theta5")
    assert np.array_equal(table["t"], np.arange(300) * 1e-3)
    got = np.column_stack([table["theta3"], table["theta4"], table["theta5"]])
    assert np.array_equal(got, THETA, equal_nan=True)
    with open(tmp_path / "out/params.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["name"], r["version"], r["tick"], json.loads(r["value_json"])) for r in rows] == [
        ("K", "2", "150", [[1.0, 2.0]]), ("on_off", "3", "299", True)]
    meta = json.loads((tmp_path / "out/metadata.json").read_text())
    assert meta["complete"] and meta["metadata"]["rig"] == "sil"


def test_cli_info_and_export(tmp_path, capsys):
    path = write_reference(tmp_path / "run.mcap")
    assert main(["log", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "complete" in out and "plant/theta [theta3, theta4, theta5]: 300 samples" in out
    assert "parameter changes: 2" in out
    assert main(["log", "export", str(path), "--out", str(tmp_path / "csv")]) == 0
    assert (tmp_path / "csv/signals/u.csv").is_file()
    assert main(["log", "info", str(tmp_path / "missing.mcap")]) == 2
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    assert main(["log", "info", str(tmp_path / "junk.mcap")]) == 2
    err = capsys.readouterr().err
    assert "no such run log" in err and "not an MCAP file" in err
