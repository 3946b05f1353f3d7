"""report.md of the HIL chapter: setup, tables, and the explanation of the lag, written from the
measured numbers (each sentence that compares two numbers picks its words from the comparison).
"""

from __future__ import annotations

from typing import Any

from brahma.experiments.hil.h3h4 import (
    BASELINE,
    NOMINAL_SYNC,
    ONE_THREAD,
    SEPARATE,
    SYNC_REALTIME,
    SYNCHRONOUS,
)
from brahma.experiments.output import ExperimentOutput

THESIS = {
    "H1": "Fig. 5.9-5.10: the tracking servo on a discretized Maxon motor model runs in real "
          "time on the VME target (VxWorks), supervised from Simulink External Mode; it follows "
          "the half-wave sine (5 rad/s) and the pulse. No numbers are given.",
    "H2": "Fig. 5.13-5.19: the same controller drives the real-time simulated motor and the "
          "physical motor at once (half-wave sine 15 rad at 5 rad/s; pulse 15 rad, 2 s "
          "period); the responses and control signals are shown in 4 s windows; the comparison "
          "validates the actuator model. No numbers are given.",
    "H3": "Fig. 5.21-5.23: one finger with dynamic (flexible) coupling between actuators and "
          "joints answers a set of test signals (Fig. 5.22) with the responses theta3..theta6.",
    "H4": "Fig. 5.25-5.27: with one physical actuator (theta5) in the loop, theta5 shows a "
          "small phase lag against the classical HIL, theta4 a smaller one (the dynamic "
          "influence of one joint on the other), theta3 and theta6 less still.",
    "cause": "§6: the lag came from the separation into different tasks - the simulation one "
             "task, the encoder reading and control of the actuator another - with different "
             "execution times.",
}

HEADINGS = {
    "H1": "## H1: motor model in real time (Fig. 5.7-5.10)",
    "H2": "## H2: simulated and physical motor, simultaneously (Fig. 5.13-5.19)",
    "H3_H4": "## H3 and H4: classical and hybrid HIL of one finger (Fig. 5.21-5.27)",
    "rig": "### H3 and H4 on the rig's processes (`brahma run`): controller node, device node",
}


def _f(v: Any, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}g}"


def intro(out: ExperimentOutput) -> None:
    out.text(
        "What runs where. Every rig here is a diagram of blocks (`brahma.blocks`) on "
        "`brahma.rt`'s executive in this process: a plant task every 1 ms tick, a controller "
        "task every 4th tick (Ts = 4 ms, Appendix C), with the simulated IP220 DAC (12 bit, "
        "±10 V) and IP-Quadrature counters (2000 counts per motor turn) between them, so the "
        "controller sees only counter readings and writes only DAC codes. H1/H2 wire the "
        "motor and Appendix C servo blocks with the board blocks; H3/H4 run the production "
        "target (`brahma.hil.target.Target`, what `brahma target` and the rig's target node "
        "run). The *physical motor* is a `brahma device` node: a separate process "
        "that stands in for a Maxon RE 25 with gearhead and encoder (full armature, stick-slip "
        "friction, backlash, quantization, its own clock, a unit whose parameters differ from "
        "the datasheet's), reached over the Zenoh link on a loopback port through the rig's "
        "board set (`brahma.hil.rig_boards.RigBoardSet`: DeviceDac / DeviceQuadrature boards "
        "behind the simulated channels) and, for H4, the rig's hybrid coupling "
        "(`HybridCoupling`), wired as the rig's target node wires them. It is a simulation "
        "(its messages carry FLAG_SIMULATED), not a motor: every \"physical\" result below is "
        "the device model's.\n\n"
        "Two schedulings. *Synchronous*: one thread, fixed order (the device read at the tick "
        "boundary, the controller first at its ticks, then the plant); a device in lockstep "
        "advances exactly one 1 ms period per DAC frame (one frame per plant tick) and answers "
        "each frame, so the run is deterministic and is run as fast as possible (in real time "
        "the rig's hybrid coupling holds the device's last reading on a late tick, which makes "
        "a run depend on the clock: see below). *Separate tasks* (the thesis, §6): the executive's "
        "multitask mode, a thread per task at its own rate (SCHED_FIFO, rate monotonic), and a "
        "device that runs free on its own 1 ms clock.")


def heading(out: ExperimentOutput, part: str) -> None:
    out.text(HEADINGS[part])


def h1(out: ExperimentOutput, m: dict[str, Any]) -> None:
    rows = []
    for name, r in m.items():
        t = r["timing"]
        rows.append([name, r["rms_error_rad"], r["max_abs_error_rad"], _f(r["lag_ms"]),
                     r["peak_voltage_V"], 100 * r["saturation_fraction"], r["peak_torque_mNm"],
                     r["max_abs_difference_to_offline_rad"],
                     f"{t['controller']['overruns']}/{t['motor']['overruns']}",
                     f"{_f(t['controller'].get('latency_p99_us'))}/"
                     f"{_f(t['motor'].get('latency_p99_us'))}"])
    out.table(["reference", "RMS error (rad)", "max error (rad)", "lag (ms)", "peak |u| (V)",
               "at ±10 V (%)", "peak torque (mN·m)", "max |θ − offline θ| (rad)",
               "overruns ctrl/motor", "latency p99 ctrl/motor (µs)"], rows)
    sine = m["sine"]
    out.text(
        f"The real-time run reproduces the offline simulation of the same loop (the control "
        f"chapter's `run_motor`, exact positions) to "
        f"{sine['max_abs_difference_to_offline_rad']:.2g} rad: the difference is the encoder's "
        "quantization (π/1000 rad a count) and the 12-bit "
        "DAC, which the offline run leaves out. The error itself is the Appendix C servo's: "
        "its closed loop on this motor is slow (continuous poles near −12.8 ± 12.4j and −199 "
        "rad/s, `brahma.control.appendix_c.closed_loop_poles`), so it lags the 5 rad/s sine "
        f"by {sine['lag_ms']:.0f} ms (cross-correlation) and rounds the pulse. The torque's "
        "250 Hz sawtooth is the DAC's 4 ms sample and hold seen through the reduced armature, "
        "whose current follows the voltage at once. Timing: the "
        "counts the controller read were always those of its own tick (synchronous mode); "
        "late ticks were caught up (policy catch_up), so the values do not depend on them.")


def h2(out: ExperimentOutput, m: dict[str, Any]) -> None:
    d = m["device"]
    rows = [[name, r["rms_difference_rad"], r["max_abs_difference_rad"],
             r["lag_physical_behind_simulated_ms"], r["rms_voltage_difference_V"],
             r["physical"]["rms_error_rad"], r["simulated"]["rms_error_rad"],
             r["lockstep_mismatches"], r["replica_max_abs_difference_rad"]]
            for name, r in m.items() if name in ("sine", "pulse")]
    out.table(["reference", "RMS(phys − sim) (rad)", "max |phys − sim| (rad)",
               "lag phys behind sim (ms)", "RMS voltage diff (V)", "RMS error phys (rad)",
               "RMS error sim (rad)", "lockstep mismatches", "max |replica − node| (rad)"],
              rows)
    diff_rows = [[k, v["nominal"], v["device"], 100 * (v["device"] / v["nominal"] - 1)]
                 for k, v in d["differences"].items()]
    diff_rows += [["dry friction, Coulomb / static (N·m)", 0.0,
                   f"{d['friction_Nm']['coulomb']:.3g} / {d['friction_Nm']['static']:.3g}",
                   "-"],
                  ["gearhead backlash (rad)", 0.0, d["backlash_rad"], "-"],
                  ["amplifier offset (V)", 0.0, d["amp_offset_V"], "-"]]
    out.text(f"The device (`DeviceModel.differences()` and its extras): unit {d['unit']}, load "
             f"{d['load']} (a flywheel on the gearhead output, as a motor on the bench), "
             f"{d['mode']} at {d['period_s'] * 1e3:g} ms per frame.")
    out.table(["value", "nominal (plant's model)", "device", "difference (%)"], diff_rows)
    att = m["attribution"]
    for name in att:
        ranked = sorted(att[name].items(), key=lambda kv: -kv[1]["rms_difference_rad"])
        out.table([f"{name}: device model", "RMS(phys − sim) (rad)", "lag (ms)"],
                  [[k, v["rms_difference_rad"], v["lag_ms"]] for k, v in ranked])
    sine = m["sine"]
    att_s = {k: v for k, v in att["sine"].items() if not k.startswith(("all", "nominal"))}
    top = sorted(att_s.items(), key=lambda kv: -kv[1]["rms_difference_rad"])
    exact = all(m[n]["replica_max_abs_difference_rad"] == 0.0 for n in ("sine", "pulse"))
    out.text(
        "Why the two motors differ. "
        + ("In lockstep the node is deterministic: the same closed loop replayed in this process "
           "on the same device model reproduces the node's counts exactly, so the H2 "
           "difference contains no timing at all, only the device's parameters. "
           if exact else
           "The replica of the loop in this process did not reproduce the node's counts "
           "exactly (see the table): part of the difference is not the device's parameters. ")
        + f"Taken one at a time (tables above), {top[0][0]} makes the largest difference "
        f"({top[0][1]['rms_difference_rad']:.3g} rad RMS on the sine), then {top[1][0]} "
        f"({top[1][1]['rms_difference_rad']:.3g} rad); the nominal device model, which still "
        "has the full armature and its flywheel, differs by "
        f"{att['sine']['nominal (datasheet values)']['rms_difference_rad']:.2g} rad. Against a "
        f"15 rad reference the whole difference is {sine['rms_difference_rad']:.3g} rad RMS and "
        f"the responses are shifted by {sine['lag_physical_behind_simulated_ms']:.2g} ms: the "
        "actuator model predicts the device's response closely, which is the point of the "
        "thesis's comparison.")


def h3_h4(out: ExperimentOutput, m: dict[str, Any]) -> None:
    runs = m["runs"]
    sig_rows = [[j, f"{mv['amplitude_rad']:g}", f"{mv['start_s']:g}", f"{mv['rise_s']:g}",
                 f"{mv['hold_s']:g}"] for j, moves in m["signals"].items() for mv in moves]
    out.text(
        f"Finger {m['finger']} (θ3 abduction, θ4-θ6 flexion), each joint driven through the "
        "flexible coupling Kc, Bc of Fig. 5.21 (the plant at 1 kHz, implicit-midpoint IMEX); "
        "the multivariable servo (Eq. 4.4-4.7) with K from eigenstructure assignment for the "
        f"{m['eigenvalues']} set on the rigid, reduced-armature linear model (cond V = "
        f"{m['gain_cond_V']:.3g}). The thesis does not give its test signals; the project's "
        "(Fig. 5.22 below): each joint a minimum-jerk rise, a hold and a return, staggered, "
        "then a grasp of θ4-θ6 together.")
    out.table(["joint", "amplitude (rad)", "start (s)", "rise (s)", "hold (s)"], sig_rows)
    joints = list(next(iter(runs.values()))["lag_ms"])
    rows = []
    for label, r in runs.items():
        rows.append([label, *[r["lag_ms"][j] for j in joints],
                     *[1e3 * r["rms_difference_rad"][j] for j in joints], r["max_abs_voltage_V"]])
    out.text(f"Lag (ms) of each run's joint responses behind the classical HIL in the "
             f"synchronous scheduling ({BASELINE}), by cross-correlation on the 1 kHz grid with "
             "parabolic sub-sample refinement (`brahma.hil.phase_lag`); positive = behind. And "
             "the RMS difference to it (mrad).")
    out.table(["run", *[f"lag {j}" for j in joints], *[f"RMS Δ {j}" for j in joints],
               "max |u| (V)"], rows)
    notes = []
    repeated = {label: [x for x in r["repeats"] if "fault" not in x]
                for label, r in runs.items() if r.get("repeats")}
    faults = {label: [x["fault"] for x in r["repeats"] if "fault" in x]
              for label, r in runs.items() if r.get("repeats")}
    n_rep = max((len(v) for v in repeated.values()), default=0)
    if n_rep > 1:
        notes.append("Each run whose values depend on the clock (every real-time run) was "
                     f"made {n_rep} times; the one with the median θ5 lag is the one shown and "
                     "analysed (θ5 lags of the repeats: "
                     + "; ".join(f"{label} " + ", ".join(f"{r['theta5_lag_ms']:+.2f}"
                                                          for r in reps)
                                 for label, reps in repeated.items()) + " ms).")
    if any(faults.values()):
        notes.append("Attempts that faulted and were made again: " + "; ".join(
            f"{label}: {f}" for label, fs in faults.items() for f in fs) + ".")
    bad = {label: r["disturbed"] for label, r in runs.items() if r.get("disturbed")}
    bad |= {f"{label}, repeat {i + 1}": r["disturbed"] for label, reps in repeated.items()
            for i, r in enumerate(reps) if r["disturbed"] and not r["chosen"]}
    if bad:
        notes.append("Disturbed real-time runs (a task woke up later than its own period at "
                     "the 99th percentile: the shared machine stalled it): "
                     + "; ".join(f"{k}: {v}" for k, v in bad.items()) + ".")
    if m.get("failed_runs"):
        notes.append("Runs that faulted at every attempt and are left out: " + "; ".join(
            f"{label}: {why.splitlines()[0]}" for label, why in m["failed_runs"].items())
            + ".")
    if notes:
        out.text(" ".join(notes))
    _lag_sources(out, runs)


def _lag_sources(out: ExperimentOutput, runs: dict[str, Any]) -> None:
    dev = {k: r for k, r in runs.items() if r["device"] is not None}
    rows = []
    for label, r in dev.items():
        age = r.get("sample_age_at_read_ms") or {}
        rows.append([label, r["device_sample_read_lag_mean_ticks"], r["predicted_read_lag_ms"],
                     _f(age.get("mean")), r["predicted_read_lag_plus_age_ms"],
                     _f(r.get("read_after_tick_ms")), _f(r.get("dac_one_way_ms")),
                     _f(r["used_sample_delay_ms"]), _f(r["device_motion_lag_ms"]),
                     _f(r["used_sample_delay_plus_device_motion_lag_ms"]),
                     r["held_motor_angle_lag_ms"], r["theta5_lag_ms"]])
    out.text("### Where θ5's lag comes from\n\n"
             "Per hybrid run, in ms unless marked: (1) the mean age in 1 ms ticks of the "
             "device reading the simulation used (the hybrid coupling reads the device at every "
             "tick and holds the previous reading on a late tick) and (2) the lag it predicts; "
             "(3) the age of the device's newest sample when the coupling read it (its send "
             "stamp; same host clock) and (4) the prediction with it; (5) how long after its "
             "tick the coupling read; (6) the DAC frame's one-way link delay to the device "
             "(which then holds it until its next own tick, 0.5 ms on average); (7) the mean "
             "delay of the sample the plant used behind the plant's own time, on the device's "
             "own clock (its samples of tick k stand at origin + k ms); (8) the lag of the "
             "device's own motion (every sample it sent, on its own clock) behind the classical "
             "run's θ5 motor, and (9) = (7) + (8), the lag that predicts for the motor angle "
             "the simulation held, (10) measured; (11) the measured θ5 joint lag. In lockstep, "
             "(7)-(9) hold by construction: the sample at tick k is the device's state at k.")
    out.table(["run", "(1) reading age (ticks)", "(2) = (1) × 1 ms", "(3) sample age",
               "(4) = (2) + (3)", "(5) read after tick", "(6) DAC link", "(7) used delay",
               "(8) device motion lag", "(9) = (7) + (8)", "(10) held motor lag",
               "(11) θ5 lag"], rows)
    off = [(label, r) for label, r in dev.items()
           if r["used_sample_delay_plus_device_motion_lag_ms"] is not None
           and abs(r["used_sample_delay_plus_device_motion_lag_ms"]
                   - r["held_motor_angle_lag_ms"]) > 0.3]
    if off:
        out.text("The predictions use mean delays. Where (9) and (10) part by more than 0.3 ms ("
                 + "; ".join(f"{label}: sample age p99 {r['sample_age_at_read_ms']['p99']:.2g} ms"
                             for label, r in off)
                 + "), the delays were far from steady (a stalled device loop or receiving "
                 "thread on this shared machine), and a mean delay no longer stands for the "
                 "shift that the cross-correlation finds in the moving parts of the signals.")
    sep, syn = runs[SEPARATE], runs[SYNCHRONOUS]
    text = [
        f"Synchronous scheduling: {_ages(syn['device_sample_read_lag_ticks'])} (the "
        f"device's state at that tick); each read waited "
        f"for the device's reply to the frame of the tick before (p50 "
        f"{syn['reply_wait_ms']['p50']:.2f} ms, p99 {syn['reply_wait_ms']['p99']:.2f} ms, "
        f"which costs wall time, not simulated time), so θ5 lags by only "
        f"{syn['theta5_lag_ms']:.3g} ms, "
        + ("within" if abs(syn["theta5_lag_ms"]) <= 4.0 else "outside")
        + " one controller period (4 ms); what remains is the device's differing parameters"
        + (f" (with the nominal unit: {runs[NOMINAL_SYNC]['theta5_lag_ms']:.3g} ms)."
           if NOMINAL_SYNC in runs else ".")
        + (_realtime_sentence(runs[SYNC_REALTIME]) if SYNC_REALTIME in runs else "")]
    age = sep["sample_age_at_read_ms"]["mean"]
    pred, pred_age = sep["predicted_read_lag_ms"], sep["predicted_read_lag_plus_age_ms"]
    meas = sep["theta5_lag_ms"]
    closer = "the reading's age alone" if abs(meas - pred) <= abs(meas - pred_age) else \
        "the reading's age plus the sample's age"
    text.append(
        f"Separate tasks: the rig's hybrid coupling reads the device's newest count at every "
        f"1 ms tick, in the plant thread, before the plant steps, and the controller's thread "
        f"counts θ5 with whichever reading is the newest when it runs. There is no sample and "
        f"hold of a control task's encoder read (the thesis's structure): the reading was "
        f"{sep['device_sample_read_lag_mean_ticks']:.2f} ticks old on average "
        f"({_ages(sep['device_sample_read_lag_ticks'])}), predicting {pred:.2f} ms, and the "
        f"count was already "
        f"{age:.2f} ms old when read (the device's own 1 ms clock phase, the link and the "
        f"receiving thread), predicting {pred_age:.2f} ms with it. Measured: θ5 lags by "
        f"{meas:.2f} ms, closer to {closer}.")
    if sep.get("device_motion_lag_ms") is not None:
        text.append(
            "Why the sample's age does not show: the servo closes its θ5 loop on the same count "
            "the simulation holds, so it drives the device's real motion ahead of that "
            f"count - the device's own motion is {sep['device_motion_lag_ms']:+.2f} ms against "
            "the classical motor, by its samples' own tick times - while the sample the "
            f"simulation used was {sep['used_sample_delay_ms']:.2f} ms behind the plant's time; "
            f"together {sep['used_sample_delay_plus_device_motion_lag_ms']:+.2f} ms, against "
            f"the measured {sep['held_motor_angle_lag_ms']:+.2f} ms of the held motor angle "
            f"and {meas:+.2f} ms of the joint.")
    if sep.get("dac_one_way_ms") is not None:
        frames_sep = (sep.get("device_node") or {}).get("frames")
        frames_syn = (syn.get("device_node") or {}).get("frames")
        text.append(
            "The DAC side: in the synchronous scheduling the board set sends the DAC image "
            f"with every plant tick ({frames_syn} frames), so the device's voltage is the "
            "simulated motors' sample and hold exactly; in separate tasks the board set sends "
            f"one frame per controller write ({frames_sep} frames), which reached the device "
            f"after {sep['dac_one_way_ms']:.2f} ms on average and then waited for the device's "
            f"next own tick ({sep['dac_hold_in_device_ms']:.1f} ms on average). That delay is "
            "inside the θ5 servo loop, like the sample's age: the servo sees both in the count "
            "and corrects for them, and what is left of them is in the device's own motion lag "
            "(8).")
    one = runs.get(ONE_THREAD)
    race = runs.get("classical, separate tasks")
    coupling = (
        f"In the one-thread run (a free device, without the thread race) θ5 lags "
        f"by {one['lag_ms']['theta5']:+.2f} ms and the others by at most "
        f"{max(abs(one['lag_ms'][j]) for j in ('theta3', 'theta4', 'theta6')):.3f} ms; the "
        "coupling of θ5 into its neighbours shows in the RMS differences: θ4 "
        f"{1e3 * one['rms_difference_rad']['theta4']:.3f} mrad, θ6 "
        f"{1e3 * one['rms_difference_rad']['theta6']:.3f}, θ3 "
        f"{1e3 * one['rms_difference_rad']['theta3']:.3f} (θ5 "
        f"{1e3 * one['rms_difference_rad']['theta5']:.3f}). " if one else "")
    text.append(
        f"θ4: {sep['lag_ms']['theta4']:+.2f} ms (separate tasks) and "
        f"{syn['lag_ms']['theta4']:+.3f} ms (synchronous); θ3 {sep['lag_ms']['theta3']:+.2f} / "
        f"{syn['lag_ms']['theta3']:+.3f} ms; θ6 {sep['lag_ms']['theta6']:+.2f} / "
        f"{syn['lag_ms']['theta6']:+.3f} ms. In separate tasks every joint also carries the "
        "race between the plant and controller threads: which one runs first at a shared tick "
        "decides whether a new voltage acts at once or a tick later"
        + (f" (the classical run in separate tasks: the plant had stepped first in "
           f"{_ahead_percent(race):.0f} % of the controller's samples, and θ3..θ6 lag "
           + ", ".join(f"{race['lag_ms'][j]:+.2f}" for j in race["lag_ms"]) + " ms). "
           if race else ". ")
        + coupling)
    off_ref = {label: r["reference_samples_off"] for label, r in runs.items()
               if r.get("reference_samples_off")}
    if off_ref:
        text.append("The test signals are played through the target's parameter schedule, "
                    "each controller sample's value set 2 ticks early; in separate tasks a "
                    "controller step that ran that far from the plant thread's tick took its "
                    "neighbour's value instead: " + "; ".join(
                        f"{label}: {k} of the samples" for label, k in off_ref.items()) + ".")
    out.text("\n\n".join(text))


def rig(out: ExperimentOutput, m: dict[str, Any]) -> None:
    r = m["reference"]
    out.text(
        "The same finger on the rig as processes: the controller on its own controller node "
        "(the thesis's control hardware), each `brahma run` with the bundled classical rig "
        "reduced to finger IV; then the hybrid rig, where θ5's actuator is also a device node "
        "(the stand-in for the physical motor, with its own clock in real time). The rig's "
        "target plays the target's own "
        f"references, so the reference here is its half-wave sine ({r['omega']} rad/s from "
        f"t = {r['t0']} s, amplitudes {r['amplitude']} rad), and the comparison is with the "
        "in-process classical run in the synchronous scheduling for that reference.")
    rows = []
    for label, x in m["runs"].items():
        lag = x["lag_ms"] or {}
        rows.append([label, " ".join(x["options"]) or "-", x["exit_code"],
                     x["watchdog_events"], x["compared_ticks"],
                     *[_f(lag.get(j)) for j in ("theta3", "theta4", "theta5", "theta6")],
                     _f(x["max_abs_difference_rad"])])
    out.table(["rig run", "options", "exit", "watchdog events", "ticks compared",
               "lag θ3 (ms)", "lag θ4", "lag θ5", "lag θ6", "max |Δθ| (rad)"], rows)
    lock = next((x for x in m["runs"].values()
                 if "--afap" in x["options"] and x["rig"] == "classical"), None)
    if lock is not None and lock["max_abs_difference_rad"] is not None:
        same = lock["max_abs_difference_rad"] == 0.0
        out.text(("In lockstep with the controller node the rig reproduces the in-process run "
                  "exactly (max difference 0 rad): the controller node is the same servo, and "
                  "the link adds no simulated time. " if same else
                  f"In lockstep with the controller node the rig differs from the in-process "
                  f"run by up to {lock['max_abs_difference_rad']:.3g} rad. ")
                 + "In real time a command acts from the tick after it arrives, as a separate "
                 "board's would: a delay inside the servo loop, which moves the responses by "
                 "the lags in the table.")
    hyb = next((x for x in m["runs"].values()
                if "--afap" in x["options"] and x["rig"] == "hybrid"), None)
    if hyb is not None and hyb["lag_ms"]:
        lag = hyb["lag_ms"]
        out.text(f"With θ5's actuator on the device node, in lockstep (no scheduling effect: "
                 f"one synchronous loop), θ5 lags the in-process run by "
                 f"{_f(lag.get('theta5'))} ms and θ4 by {_f(lag.get('theta4'))} ms, up to "
                 f"{hyb['max_abs_difference_rad']:.3g} rad apart: what the device's own "
                 "differences (friction, backlash, its unit's parameters, quantization) do. "
                 "In real time the device's own clock and the link add to it.")
    for label, x in m["runs"].items():
        if x.get("failed_attempts"):
            out.text(f"The rig run \"{label}\" was made again after attempts that did not "
                     "complete on this loaded machine: " + "; ".join(x["failed_attempts"]))
        if x["exit_code"] != 0:
            out.text(f"The rig run \"{label}\" did not complete (exit code {x['exit_code']}, "
                     f"{x['compared_ticks']} ticks logged before it ended): {x['outcome']}")


def _ages(hist: dict[Any, int]) -> str:
    """The ages (ticks) of the readings the plant used, in words."""
    h = {int(k): v for k, v in hist.items()}
    fresh = 100.0 * h.get(0, 0) / max(1, sum(h.values()))
    held = [k for k, v in h.items() if k > 0 and v]
    return (f"{fresh:.1f} % of the ticks used the reading of their own tick"
            + (f", the others one held over late ticks, up to {max(held)} ticks old" if held
               else ""))


def _ahead_percent(run: dict[str, Any]) -> float:
    """Share of controller samples that read the plant's state of the next tick (lag -1)."""
    hist = {int(k): v for k, v in run["counts_read_lag_ticks"].items()}
    return 100.0 * sum(v for k, v in hist.items() if k < 0) / max(1, sum(hist.values()))


def _realtime_sentence(r: dict[str, Any]) -> str:
    t = r["timing"]
    diff = r["max_abs_difference_to_as_fast_as_possible_rad"]
    return (f" Run in real time instead, the synchronous scheduling overran "
            f"{t['<tick>']['overruns']} of {t['<tick>']['activations']} ticks (the lockstep "
            f"round trip is about a tick long) and caught up; on {r['held_readings']} late "
            "ticks the rig's hybrid coupling held the device's previous reading (it does so "
            "for any device, `HybridCoupling`), and its joint angles differ from the "
            f"as-fast-as-possible run's by {diff:.3g} rad"
            + (": the lockstep scheduling did not depend on the clock." if diff == 0 else
               ": with the rig's coupling a real-time lockstep run depends on the clock "
               "through its late ticks."))


def thesis(out: ExperimentOutput, metrics: dict[str, Any]) -> None:
    h1, h2 = metrics["H1"], metrics["H2"]
    l5, l4 = metrics["phase_lag_theta5_ms"], metrics["phase_lag_theta4_ms"]
    l3, l6 = metrics["phase_lag_theta3_ms"], metrics["phase_lag_theta6_ms"]
    rows = [
        ["H1", THESIS["H1"], f"sine: RMS error {h1['sine']['rms_error_rad']:.3g} rad, lag "
         f"{h1['sine']['lag_ms']:.0f} ms, peak {h1['sine']['peak_voltage_V']:.2g} V; pulse: peak "
         f"{h1['pulse']['peak_voltage_V']:.2g} V, {100 * h1['pulse']['saturation_fraction']:.0f}"
         " % of samples at ±10 V"],
        ["H2", THESIS["H2"], f"RMS(phys − sim) {h2['sine']['rms_difference_rad']:.3g} rad "
         f"(sine), {h2['pulse']['rms_difference_rad']:.3g} rad (pulse) on 15 rad; lag "
         f"{h2['sine']['lag_physical_behind_simulated_ms']:.2g} ms"],
        ["H3", THESIS["H3"], "Fig. 5.23; classical run (synchronous): RMS tracking error "
         + ", ".join(f"{j.replace('theta', 'θ')} {1e3 * v:.0f}" for j, v in
                     metrics["H3_H4"]["runs"][BASELINE]["rms_tracking_error_rad"].items())
         + f" mrad, peak |u| {metrics['H3_H4']['runs'][BASELINE]['max_abs_voltage_V']:.2g} V"],
        ["H4", THESIS["H4"], f"separate tasks: θ5 {l5['separate_tasks']:+.2f}, θ4 "
         f"{l4['separate_tasks']:+.2f}, θ3 {l3['separate_tasks']:+.2f}, θ6 "
         f"{l6['separate_tasks']:+.2f} ms; synchronous: θ5 {l5['synchronous']:+.3f}, θ4 "
         f"{l4['synchronous']:+.3f}, θ3 {l3['synchronous']:+.3f}, θ6 {l6['synchronous']:+.3f} "
         "ms"],
        ["cause", THESIS["cause"], "the age of the device sample in the simulation (the rig's "
         "hybrid coupling reads the device at every plant tick: the link, the device's clock "
         "phase and late ticks) and the thread race; removed by the synchronous scheduling "
         "(lockstep device, one thread)"],
    ]
    out.text("## The thesis's statements beside this reproduction")
    out.table(["", "thesis", "here"], rows)


def limits(out: ExperimentOutput) -> None:
    out.text(
        "## Limits\n\n"
        "- The \"physical\" motor is the device node's model, not a motor: H2's agreement and "
        "H4's lags are those of a stand-in whose differences from the plant were chosen "
        "(`brahma.io.sim.bench_motor` unit bench-1), not measured on the thesis's RE 25.\n"
        "- The target is a Python executive on a shared 2-core machine without a real-time "
        "kernel; the separate-task numbers (thread race, sample ages) change from run to run "
        "and are reported, not asserted. The synchronous numbers do not: the lockstep runs "
        "as fast as possible are deterministic.\n"
        "- The thesis gives neither its test signals (Fig. 5.22) nor numbers for its lags; the "
        "comparison is with its qualitative statements only.\n"
        "- The H3/H4 test signals are played through the target's parameter schedule (the "
        "target's reference kinds have no minimum-jerk move), one amplitude change per "
        "controller sample.\n"
        "- The main H3/H4 runs keep the controller in the target process (the thesis's target "
        "ran plant and controller on one board too). The rig runs (`brahma run`) put it on its "
        "own node (and, hybrid, θ5's device) but play the target's half-wave sine, not the test "
        "signals. On this 2-core machine a real-time rig run can trip its watchdog, its "
        "stale-stream check or its lag guard when other work loads it; such runs are made "
        "again and reported.")

