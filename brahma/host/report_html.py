"""The HTML report of a rig run (`brahma run`): one self-contained file with the figures as
embedded PNGs (reference vs response, error, voltage), the timing table, the link's latency
and loss per direction, and the watchdog and E-stop events, read back from the run's MCAP logs.

    analysis = analyze_run(run_dir)           # RunAnalysis: signals, tables, tracking figure
    write_report(run_dir, analysis, facts)    # run_dir / "report.html"
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from brahma.logs import read_log

TRACKING_WINDOW_S = 0.5  # the tracking figure: the last this many seconds of the run


@dataclass
class RunAnalysis:
    """What the report shows, computed from the logs (also used by tests and `brahma run`)."""

    joints: list[str]
    signals: dict[str, Any]  # name -> reader Signal (ticks, t, values)
    timing: dict[str, Any] | None  # the target's summary record
    link: dict[str, Any] | None  # the target's link record
    events: list[dict[str, Any]]  # watchdog / E-stop events
    controller: dict[str, Any] | None  # the controller node's summary record
    complete: bool
    tracking_rad: float | None  # max |reference - joint angle| over the last window
    reached: float | None  # min over joints of joint angle / reference at the end (1: reached)
    notes: list[str] = field(default_factory=list)


def analyze_run(run_dir: Path) -> RunAnalysis:
    """Read `target.mcap` (and `controller.mcap` if there) of a run directory."""
    log = read_log(Path(run_dir) / "target.mcap")
    timing = [r for r in log.timing if r.get("kind") == "summary"]
    link = [r for r in log.timing if r.get("kind") == "link"]
    events = [r for r in log.timing if r.get("kind") == "event"]
    ctl_path = Path(run_dir) / "controller.mcap"
    controller = None
    notes = []
    if ctl_path.is_file():
        clog = read_log(ctl_path)
        done = [r for r in clog.timing if r.get("kind") == "summary"]
        controller = done[-1] if done else None
        if not clog.complete:
            notes.append("the controller node's log is cut short (the node was killed)")
    if not log.complete:
        notes.append("the target's log is cut short (the target was killed)")
    joints = list(log.metadata.get("joints") or [])
    tracking, reached = _tracking(log.signals, log.metadata)
    return RunAnalysis(joints=joints, signals=log.signals, timing=timing[-1] if timing else None,
                       link=link[-1] if link else None, events=events, controller=controller,
                       complete=log.complete, tracking_rad=tracking, reached=reached,
                       notes=notes)


def _tracking(signals: dict[str, Any], meta: dict[str, Any]) -> tuple[float | None, float | None]:
    """max |reference - joint angle| over the last window, and how far the joints got
    (min over joints with a reference of |joint| / |reference| there)."""
    ref, joint = signals.get("reference"), signals.get("joint_angle")
    if ref is None or joint is None or not len(ref.t) or not len(joint.t):
        return None, None
    t_end = min(ref.t[-1], joint.t[-1])
    rsel = ref.t >= t_end - TRACKING_WINDOW_S
    jsel = joint.t >= t_end - TRACKING_WINDOW_S
    if not rsel.any() or not jsel.any():
        return None, None
    # the reference on the plant's ticks (held between controller samples)
    idx = np.clip(np.searchsorted(ref.ticks, joint.ticks[jsel], side="right") - 1, 0, None)
    r = ref.values[idx]
    err = float(np.max(np.abs(r - joint.values[jsel])))
    last_r, last_j = ref.values[-1], joint.values[-1]
    nz = np.abs(last_r) > 1e-9
    reached = float(np.min(last_j[nz] / last_r[nz])) if nz.any() else None
    return err, reached


# ----------------------------------------------------------------------------- figures

def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _figures(a: RunAnalysis) -> list[tuple[str, str]]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    s = a.signals
    fingers = list(dict.fromkeys(j.split("_")[0] for j in a.joints))
    cols = range(len(a.joints))
    hold = s.get("safe_hold")
    held = None if hold is None else hold.t[hold.values[:, 0] > 0.5]

    def shade(ax: Any) -> None:
        if held is not None and len(held):
            ax.plot(held, np.zeros_like(held), "|", color="red", ms=8,
                    label="outputs held at 0 V")

    specs = [("Reference (dashed) and joint angle, per finger", "joint_angle", "reference",
              "rad"),
             ("Error: reference - measured angle (from the counts)", "error", None, "rad"),
             ("Voltage at the DAC pins", "voltage", None, "V")]
    for title, name, ref, unit in specs:
        if name not in s or not len(s[name].t):
            continue
        fig, axes = plt.subplots(1, max(1, len(fingers)), figsize=(4.2 * max(1, len(fingers)),
                                                                     3.0), squeeze=False)
        for ax, finger in zip(axes[0], fingers or [""], strict=True):
            for k in cols:
                if not a.joints[k].startswith(finger):
                    continue
                line, = ax.plot(s[name].t, s[name].values[:, k], lw=1,
                                label=a.joints[k].split("_", 1)[1])
                if ref is not None and ref in s:
                    ax.plot(s[ref].t, s[ref].values[:, k], "--", lw=0.8,
                            color=line.get_color())
            if name == "voltage":
                shade(ax)
            ax.set_title(f"finger {finger}" if finger else name, fontsize=9)
            ax.set_xlabel("t (s)")
            ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        fig.suptitle(title, fontsize=10, y=1.03)
        out.append((title, _png(fig)))
        plt.close(fig)
    return out


# ----------------------------------------------------------------------------- tables

def _lag_text(lag: dict[str, Any] | None) -> str:
    if not lag:
        return ""
    return (f"; largest lag behind real time {lag['max_seen_ms']:.1f} ms (guard at "
            f"{lag['max_lag_ms']:g} ms, tripped {lag['events']} times)")


def _table(headers: list[str], rows: list[list[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in r) + "</tr>"
                   for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _us(summary: dict[str, Any] | None, key: str) -> float | None:
    if not summary or summary.get(key) is None:
        return None
    return summary[key] * 1e6


def timing_rows(timing: dict[str, Any] | None) -> list[list[Any]]:
    rows = []
    for name, t in (timing or {}).get("tasks", {}).items():
        ex, lat = t.get("exec") or {}, t.get("latency") or {}
        rows.append([name, t.get("divisor"), t.get("activations"), t.get("overruns"),
                     t.get("skipped"), _us(ex, "mean_s"), _us(ex, "p99_s"), _us(ex, "max_s"),
                     _us(lat, "p50_s"), _us(lat, "p99_s"), _us(lat, "max_s")])
    return rows


def certificate_rows(cert: dict[str, Any] | None) -> list[list[Any]]:
    """The timing certificate's histograms, one row per latency bin: its range (us), the tick's
    wake-ups and the sensor-to-command round trips in it."""
    if not cert:
        return []
    edges = [e * 1e6 for e in cert.get("latency_edges_s", [])]
    wake = (cert.get("wake_latency") or {}).get("histogram") or []
    s2c = (cert.get("sensor_to_command") or {}).get("histogram") or []
    rows = []
    for i, lo in enumerate(edges):
        hi = f"{edges[i + 1]:g}" if i + 1 < len(edges) else "inf"
        rows.append([f"[{lo:g}, {hi})", wake[i] if i < len(wake) else None,
                     s2c[i] if i < len(s2c) else None])
    return rows


def certificate_facts(cert: dict[str, Any] | None) -> list[list[Any]]:
    """The certificate's counts and the machine's state over the run."""
    if not cert:
        return []
    m = cert.get("machine") or {}
    mem = m.get("memory_bytes") or {}
    rows = [["overruns per task", cert.get("overruns")],
            ["skipped activations per task", cert.get("skipped")]]
    if "watchdog_trips" in cert:
        rows += [["watchdog deadline (ms)", cert["watchdog_deadline_s"] * 1e3],
                 ["watchdog trips / halts", f"{cert['watchdog_trips']} / "
                                            f"{cert.get('watchdog_halts')}"],
                 ["lag guard holds", cert.get("lag_holds")]]
    rows += [["load average at the start (1/5/15 min)", m.get("load_avg_start")],
             ["load average at the end", m.get("load_avg_end")],
             ["CPU steal over the run (%)", m.get("steal_pct")], ["CPUs", m.get("cpus")]]
    rows += [[f"target memory: {k.replace('_', ' ')} (MiB)", v / 2**20] for k, v in mem.items()]
    return rows


def link_rows(link: dict[str, Any] | None,
              controller: dict[str, Any] | None = None) -> list[list[Any]]:
    """Per direction: messages, lost, one-way latency p50/p99/max (us). The target -> controller
    direction from the controller node's final summary if there is one (its log), else from
    its last periodic report to the target."""
    if not link:
        return []
    rows = []

    def add(what: str, stream: dict[str, Any] | None) -> None:
        if not stream:
            return
        lat = stream.get("latency") or {}
        rows.append([what, stream.get("received"), stream.get("lost"),
                     stream.get("duplicates"), _us(lat, "p50_s"), _us(lat, "p99_s"),
                     _us(lat, "max_s")])

    remote = link.get("remote") or {}
    ctl = controller or link.get("controller") or {}
    add("target -> controller (sensor frames)", ctl.get("target_to_controller"))
    add("controller -> target (DAC commands)", remote.get("controller_to_target"))
    rtt = remote.get("rtt")
    if rtt and rtt.get("count"):
        rows.append(["round trip: frame sent -> its command latched", rtt["count"], None, None,
                     _us(rtt, "p50_s"), _us(rtt, "p99_s"), _us(rtt, "max_s")])
    received = (link.get("target") or {}).get("received", {})
    for topic, inbox in sorted(received.items()):
        if topic.startswith("device/") and topic.endswith("/sensors"):
            for node, stream in inbox.get("streams", {}).items():
                add(f"device {topic.split('/')[1]} (node {node}) -> target (counts)", stream)
    return rows


def write_report(run_dir: Path, analysis: RunAnalysis, facts: dict[str, Any]) -> Path:
    """Write `run_dir/report.html`; `facts`: title lines (rig, status, processes...)."""
    a = analysis
    parts = [f"<h1>{html.escape(str(facts.get('title', 'brahma run')))}</h1>"]
    parts.append(_table(["", ""], [[k, v] for k, v in facts.items() if k != "title"
                                   and not isinstance(v, (list, dict))]))
    if facts.get("processes"):
        parts.append("<h2>Processes</h2>" + _table(["process", "role", "pid", "end"],
                                                    facts["processes"]))
    track = [["max |reference - joint angle| over the last "
              f"{TRACKING_WINDOW_S:g} s (rad)", a.tracking_rad],
             ["min over joints of joint angle / reference at the end", a.reached],
             ["target log complete", a.complete]]
    parts.append("<h2>Tracking</h2>" + _table(["", ""], track))
    for title, png in _figures(a):
        parts.append(f"<h2>{html.escape(title)}</h2><img alt='{html.escape(title)}' "
                     f"src='data:image/png;base64,{png}'>")
    parts.append("<h2>Task timing (target)</h2>" + _table(
        ["task", "divisor", "runs", "overruns", "skipped", "exec mean us", "exec p99 us",
         "exec max us", "latency p50 us", "latency p99 us", "latency max us"],
        timing_rows(a.timing)))
    cert = (a.timing or {}).get("certificate")
    if cert:
        parts.append("<h2>Timing certificate</h2>" + _table(["", ""], certificate_facts(cert))
                     + _table(["latency (us)", "tick wake-ups", "sensor-to-command"],
                              certificate_rows(cert)))
    parts.append("<h2>Link: latency and loss per direction</h2>" + _table(
        ["stream", "messages", "lost", "duplicates", "p50 us", "p99 us", "max us"],
        link_rows(a.link, a.controller)))
    remote = (a.link or {}).get("remote") or {}
    if remote.get("command_delay_ticks"):
        parts.append("<p>Ticks from a sensor frame to its command on the DAC pins (ticks: "
                     f"commands): {html.escape(str(remote['command_delay_ticks']))}; late "
                     f"(catch-up) target ticks: {remote.get('late_ticks')}"
                     f"{_lag_text(remote.get('lag'))}</p>")
    ev_rows = [[e.get("source", ""), e.get("event"), e.get("tick"), e.get("applied_tick"),
                e.get("command_tick"), e.get("text") or e.get("action") or e.get("outputs")]
               for e in a.events]
    parts.append("<h2>Watchdog, lag and E-stop events</h2>" + (_table(
        ["source", "event", "tick", "last command applied at", "its tick", "what"], ev_rows)
        if ev_rows else "<p>none</p>"))
    if a.controller:
        c = a.controller
        parts.append("<h2>Controller node</h2>" + _table(["", ""], [
            ["exit", c.get("exit_reason")], ["frames", (c.get("counts") or {}).get("frames")],
            ["response p50 us", _us(c.get("response"), "p50_s")],
            ["response p99 us", _us(c.get("response"), "p99_s")]]))
    for line in [*a.notes, *facts.get("events", [])]:
        parts.append(f"<p>{html.escape(str(line))}</p>")
    style = ("body{font-family:sans-serif;max-width:1400px;margin:1em auto}"
             "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;"
             "padding:2px 6px;font-size:13px}img{max-width:100%}")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>"
            f"{html.escape(str(facts.get('title', 'brahma run')))}</title><style>{style}"
            f"</style></head><body>{''.join(parts)}</body></html>")
    path = Path(run_dir) / "report.html"
    path.write_text(page)
    return path
