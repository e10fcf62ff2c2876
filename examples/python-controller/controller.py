#!/usr/bin/env python3
"""A controller for the omnifuzz loop, in Python: a law of its own (not the paper's fuzzy
systems), eq. 16's feedback linearization to wheel torques, and the protocol of
docs/protocol.md through iceoryx2's Python binding.

The law: a velocity reference towards the target (cruise speed, slowing linearly inside
`--slow-radius` so the robot stops on it), pushed away from the obstacle where the obstacle
will be at the closest approach (within `--lookahead` s) and turned round its side, tracked
by a velocity loop whose acceleration is limited; the heading is held. It is a
demonstration of the protocol with a law simple enough to read, not a rival to the fuzzy
controller.

Run by `omnifuzz run --controller-cmd "python3 controller.py"` (or by `omnifuzz
conformance --role controller -- python3 controller.py`), which sets OMNIFUZZ_NAMESPACE,
OMNIFUZZ_SCENARIO and OMNIFUZZ_MODE; by hand, give --namespace and --scenario.
"""

import argparse
import math
import os
import sys
import time
import tomllib

import iceoryx2 as iox2

from omnifuzz_loop import (
    COMMAND_SATURATED,
    FRAME_END_OF_RUN,
    TRACK_COASTING,
    TRACK_TRACKING,
    VERSION,
    Intake,
    Loop,
    RosterView,
    Stop,
    WheelCommand,
    die_with_launcher,
    drain,
    finite,
    launcher_pid,
    now_ns,
    owner_of,
    roster_launcher,
)

# Drive directions of the wheels at φ = 150°, 30°, 270° (common/src/robot.rs): (sin φ, cos φ).
WHEEL_SIN_COS = ((0.5, -math.sqrt(3) / 2), (0.5, math.sqrt(3) / 2), (-1.0, 0.0))


class Dynamics:
    """Eq. 14–16 for the scenario's robot, inverted in closed form: `u = B(x)⁻¹(u* − A(x)x)`."""

    def __init__(self, p: dict):
        m, iw, iv = p["mass_kg"], p["wheel_inertia"], p["body_inertia"]
        c, k, r, l = p["wheel_friction"], p["drive_gain"], p["wheel_radius_m"], p["wheel_base_m"]
        trans = 3 * iw + 2 * m * r * r
        rot = 3 * iw * l * l + iv * r * r
        self.friction = -3 * c / trans
        self.gyro = 3 * iw / trans
        self.rotation = -3 * c * l * l / rot
        kt, kr = 2 * k * r / trans, k * r * l / rot
        self.inv_kt, self.inv_kr = 2 / (3 * kt), 1 / (3 * kr)
        self.limit = p["torque_limit"]

    def torques(self, robot, desired):
        _, _, theta, vx, vy, omega = robot
        g = self.gyro * omega
        fx = desired[0] - (self.friction * vx - g * vy)
        fy = desired[1] - (g * vx + self.friction * vy)
        spin = (desired[2] - self.rotation * omega) * self.inv_kr
        st, ct = math.sin(theta), math.cos(theta)
        u = [self.inv_kt * (-(st * cp + ct * sp) * fx + (ct * cp - st * sp) * fy) + spin for sp, cp in WHEEL_SIN_COS]
        peak = max(abs(v) for v in u)
        if peak > self.limit:
            return [v * self.limit / peak for v in u], True
        return u, False


class Law:
    """The velocity-field law (see the module's docs); its gains are the command line's."""

    def __init__(self, scenario: dict, a):
        self.heading = scenario["robot"].get("theta", 0.0)
        self.radii = scenario["robot"]["params"]["radius_m"] + scenario["obstacle"]["radius_m"]
        self.a = a

    def desired_accel(self, robot, target, obstacle):
        a = self.a
        x, y, theta, vx, vy, omega = robot
        dx, dy = target[0] - x, target[1] - y
        d = math.hypot(dx, dy)
        speed = a.cruise * min(1.0, d / a.slow_radius)
        rx, ry = (speed * dx / d, speed * dy / d) if d > 1e-9 else (0.0, 0.0)
        if obstacle is not None:
            ox, ovx, oy, ovy = obstacle
            px, py = ox - x, oy - y
            wx, wy = ovx - vx, ovy - vy
            w2 = wx * wx + wy * wy
            t = min(max(-(px * wx + py * wy) / w2, 0.0), a.lookahead) if w2 > 1e-12 else 0.0
            qx, qy = px + wx * t, py + wy * t  # the obstacle at the closest approach
            q = math.hypot(qx, qy)
            gap = q - self.radii - a.margin
            if q > 1e-9 and gap < a.influence:
                push = a.repulsion * (1.0 / max(gap, 0.05) - 1.0 / a.influence)
                ux, uy = -qx / q, -qy / q  # away from it
                # Round the side the target is on, so that the push does not stall the robot.
                side = 1.0 if (ux * dy - uy * dx) < 0 else -1.0
                rx += push * (ux - side * uy * a.swirl)
                ry += push * (uy + side * ux * a.swirl)
        ax, ay = a.gain * (rx - vx), a.gain * (ry - vy)
        norm = math.hypot(ax, ay)
        if norm > a.max_accel:
            ax, ay = ax * a.max_accel / norm, ay * a.max_accel / norm
        err = math.remainder(theta - self.heading, math.tau)
        return (ax, ay, -4.0 * omega - 4.0 * err)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--namespace", default=os.environ.get("OMNIFUZZ_NAMESPACE"), help="the loop's namespace [OMNIFUZZ_NAMESPACE]")
    p.add_argument("--scenario", default=os.environ.get("OMNIFUZZ_SCENARIO"), help="the effective scenario TOML [OMNIFUZZ_SCENARIO]")
    p.add_argument("--mode", default=os.environ.get("OMNIFUZZ_MODE", "realtime"), choices=["realtime", "lockstep"])
    p.add_argument("--cruise", type=float, default=0.7, help="cruise speed, m/s")
    p.add_argument("--slow-radius", type=float, default=1.0, help="slow down inside this distance of the target, m")
    p.add_argument("--gain", type=float, default=3.0, help="velocity loop gain, 1/s")
    p.add_argument("--max-accel", type=float, default=1.5, help="acceleration limit, m/s²")
    p.add_argument("--influence", type=float, default=1.5, help="the obstacle is felt within this gap, m")
    p.add_argument("--repulsion", type=float, default=0.4, help="repulsion gain, m²/s")
    p.add_argument("--swirl", type=float, default=1.0, help="sideways share of the push")
    p.add_argument("--margin", type=float, default=0.15, help="extra clearance, m")
    p.add_argument("--lookahead", type=float, default=2.0, help="closest-approach horizon, s")
    p.add_argument("--answer-twice", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args()
    if not a.namespace or not a.scenario:
        p.error("no namespace or scenario: run me through omnifuzz, or give --namespace and --scenario")
    with open(a.scenario, "rb") as f:
        scenario = tomllib.load(f)
    stop = Stop()
    die_with_launcher()
    dynamics = Dynamics(scenario["robot"]["params"])
    law = Law(scenario, a)
    period_ns = int(round(1e9 / scenario["rate_hz"]))
    # Realtime: answer from the last estimate when this frame's is not in by half a period.
    budget_ns = period_ns // 2 if a.mode == "realtime" else None

    lp = Loop(a.namespace, "controller")
    frames, estimates = lp.subscriber("sensor"), lp.subscriber("estimate")
    commands, wake_plant = lp.publisher("command"), lp.notifier("command")
    on_frame, on_estimate = lp.listener("sensor"), lp.listener("estimate")
    # A launched run: the launcher's roster says who fills each role. By hand: the first
    # claimant is believed (the weaker rule), as the first line says.
    roster = RosterView(lp, roster_launcher()) if roster_launcher() else None
    if roster is not None:
        # Read before claiming: the plant starts once we have claimed, and a frame that came
        # before the roster would be nobody's, dropped — a lockstep plant would then wait
        # for its answer in vain. The launcher hands the roster to a new subscriber on its
        # next turn; nothing signals that, so this looks every 5 ms, for at most 10 s.
        deadline = time.monotonic() + 10.0
        while roster.current() is None and time.monotonic() < deadline and not stop.requested:
            time.sleep(0.005)
    lp.claim()
    waitset = iox2.WaitSetBuilder.new().signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc)
    guards = [waitset.attach_notification(on_frame), waitset.attach_notification(on_estimate)]
    if roster is None:
        print("the first process to claim each role in namespace '%s' is believed (%s)"
              % (a.namespace, "a run across hosts" if launcher_pid() else "started by hand"), file=sys.stderr, flush=True)
    plant, estimator = owner_of(lp, "plant", roster), owner_of(lp, "estimator", roster)
    frame_intake, estimate_intake = Intake(), Intake()
    pending = None  # the newest unanswered frame and when it came
    by_cycle = {}  # this run's estimates not yet used, by cycle
    last = None  # the newest current estimate
    answered = 0
    print("controller (python) in namespace '%s', %s" % (a.namespace, a.mode), file=sys.stderr, flush=True)

    def answer(f, e, t_in):
        t0 = now_ns()
        obstacle = tuple(e.state) if e is not None and e.status in (TRACK_TRACKING, TRACK_COASTING) else None
        # The frame names the waypoint: the plant keeps the route, so nothing here has to.
        desired = law.desired_accel(tuple(f.robot), tuple(f.target), obstacle)
        u, saturated = dynamics.torques(tuple(f.robot), desired)
        c = WheelCommand()
        c.version, c.epoch, c.cycle, c.t_sensor_ns = VERSION, f.epoch, f.cycle, f.t_sensor_ns
        c.flags = COMMAND_SATURATED if saturated else 0
        c.torques[:] = u
        c.desired_accel[:] = desired
        nan = float("nan")
        c.force, c.alpha, c.estimate_trace, c.estimate_nis = nan, nan, nan, nan
        c.fuzzy_inputs[:] = [nan] * 5
        if e is not None:
            c.t_estimate_ns, c.estimate_status, c.estimate_flags = e.t_estimate_ns, e.status, e.flags
            c.estimate[:] = e.state
            c.estimate_trace = sum(e.covariance[i * 5] for i in range(4))
            c.estimate_nis, c.estimate_compute_ns = e.nis, e.compute_ns
        else:
            # Answered without one: the stamp says when (0 would read as a hop since boot).
            c.t_estimate_ns = now_ns()
            c.estimate[:] = [nan] * 4
        c.compute_ns = now_ns() - t0
        c.t_command_ns = now_ns()
        commands.send_copy(c)
        wake_plant.notify()
        if a.answer_twice:
            # The broken example's second answer: sent, not notified — the plant meets it
            # when it next looks, and the first answer's time is not spent on a second
            # wake-up of the plant on the loop's CPU.
            commands.send_copy(c)

    while not stop.requested:
        waitset.wait_and_process_with_timeout(iox2.Duration.from_millis(20))
        on_frame.try_wait()
        on_estimate.try_wait()
        t = now_ns()
        for f in drain(frames, plant, frame_intake):
            if f.version != VERSION or not finite(f.robot) or not finite(f.target):
                frame_intake.rejected += 1
                continue
            if f.flags & FRAME_END_OF_RUN:
                print("end of run: %d frames answered, %d messages rejected (%d foreign)" % (
                    answered, frame_intake.rejected + estimate_intake.rejected,
                    frame_intake.foreign + estimate_intake.foreign), file=sys.stderr)
                return 0
            verdict = frame_intake.admit(f.epoch, f.cycle)
            if verdict == "reject":
                continue
            if verdict == "restart":  # a new run: forget the old one's estimates
                by_cycle.clear()
                last = None
            pending = (f, t)
        for e in drain(estimates, estimator, estimate_intake):
            current = e.status in (TRACK_TRACKING, TRACK_COASTING)
            bad = e.version != VERSION or (current and not (finite(e.state) and finite(e.covariance)))
            if bad or e.epoch != frame_intake.epoch or estimate_intake.admit(e.epoch, e.cycle) == "reject":
                estimate_intake.rejected += 1
                continue
            by_cycle[e.cycle] = e
            last = e
        if pending is not None:
            f, t_in = pending
            e = by_cycle.pop(f.cycle, None)
            if e is None and (budget_ns is None or now_ns() - t_in < budget_ns):
                continue
            answer(f, e if e is not None else last, t_in)
            answered += 1
            pending = None
            for k in [k for k in by_cycle if k <= f.cycle]:
                del by_cycle[k]
    del guards
    print("stopped by signal %d after %d frames" % (stop.signal, answered), file=sys.stderr)
    return 128 + stop.signal


if __name__ == "__main__":
    sys.exit(main())
