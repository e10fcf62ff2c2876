"""The omnifuzz loop's protocol (docs/protocol.md, layout version 3) for a process of
your own, over iceoryx2's Python binding (`pip install iceoryx2==0.10.0`).

What is here is the protocol, not a control law: the three messages as ctypes structs of
the documented layout, the loop's services opened with the settings the Rust processes
use, whom to believe (the launcher's roster in a launched run, the role's claimant when
started by hand: docs/protocol.md, "Who may fill a role"), and the intake every receiver
applies (validate, follow a newer epoch, drop an old or repeated cycle, stop at the end of
run). `controller.py` builds a controller on it.
"""

import ctypes
import math
import os
import signal
import sys
import time

import iceoryx2 as iox2

VERSION = 3
FRAME_PIXEL_VALID = 1 << 0
FRAME_END_OF_RUN = 1 << 1
FRAME_SKIPPED = 1 << 2
COMMAND_SATURATED = 1 << 0
# Receivers drop magnitudes above this (common/src/messages.rs, MAX_MAGNITUDE).
MAX_MAGNITUDE = 1e6
TRACK_UNINITIALIZED, TRACK_TRACKING, TRACK_COASTING, TRACK_LOST = 0, 1, 2, 3


class SensorFrame(ctypes.Structure):
    """`omnifuzz.SensorFrame.v3`, 128 bytes: plant → estimator, controller."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("epoch", ctypes.c_uint64),
        ("cycle", ctypes.c_uint64),
        ("t_sensor_ns", ctypes.c_uint64),
        ("sim_time", ctypes.c_double),
        ("robot", ctypes.c_double * 6),
        ("pixel", ctypes.c_double * 2),
        ("leg", ctypes.c_uint64),
        ("target", ctypes.c_double * 2),  # the waypoint to steer to (the plant keeps the route)
    ]

    @staticmethod
    def type_name() -> str:
        return "omnifuzz.SensorFrame.v3"


class ObstacleEstimate(ctypes.Structure):
    """`omnifuzz.ObstacleEstimate.v3`, 224 bytes: estimator → controller."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("epoch", ctypes.c_uint64),
        ("cycle", ctypes.c_uint64),
        ("t_sensor_ns", ctypes.c_uint64),
        ("t_estimate_ns", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("state", ctypes.c_double * 4),
        ("covariance", ctypes.c_double * 16),
        ("nis", ctypes.c_double),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "omnifuzz.ObstacleEstimate.v3"


class WheelCommand(ctypes.Structure):
    """`omnifuzz.WheelCommand.v3`, 224 bytes: controller → plant."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("epoch", ctypes.c_uint64),
        ("cycle", ctypes.c_uint64),
        ("t_sensor_ns", ctypes.c_uint64),
        ("t_estimate_ns", ctypes.c_uint64),
        ("t_command_ns", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("torques", ctypes.c_double * 3),
        ("force", ctypes.c_double),
        ("alpha", ctypes.c_double),
        ("fuzzy_inputs", ctypes.c_double * 5),
        ("estimate", ctypes.c_double * 4),
        ("estimate_trace", ctypes.c_double),
        ("estimate_nis", ctypes.c_double),
        ("estimate_status", ctypes.c_uint32),
        ("estimate_flags", ctypes.c_uint32),
        ("estimate_compute_ns", ctypes.c_uint64),
        ("desired_accel", ctypes.c_double * 3),
    ]

    @staticmethod
    def type_name() -> str:
        return "omnifuzz.WheelCommand.v3"


assert ctypes.sizeof(SensorFrame) == 128
assert SensorFrame.target.offset == 112
assert ctypes.sizeof(ObstacleEstimate) == 224
assert ctypes.sizeof(WheelCommand) == 224
assert WheelCommand.desired_accel.offset == 200


ROLES = ("plant", "estimator", "controller")  # the roster's order (Role::ALL)
ROSTER_VERSION = 1


class Roster(ctypes.Structure):
    """`omnifuzz.Roster.v1`, 24 bytes: the launcher's word on which process fills each role."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("launcher", ctypes.c_uint32),
        ("generation", ctypes.c_uint64),
        ("pids", ctypes.c_uint32 * 3),  # ROLES order; 0: vacant
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "omnifuzz.Roster.v1"


def parent_of(pid: int):
    """A process's parent, from /proc/<pid>/stat (None if it is gone)."""
    try:
        with open("/proc/%d/stat" % pid) as f:
            stat = f.read()
    except OSError:
        return None
    # "pid (comm) state ppid ...": the name may hold spaces and parentheses.
    return int(stat.rsplit(")", 1)[1].split()[1])


def descends_from(pid: int, root: int) -> bool:
    """Whether `pid` is `root` or below it (a wrapper script's program), at most 16 deep."""
    for _ in range(16):
        if pid == root:
            return True
        parent = parent_of(pid)
        if parent is None or parent <= 1 or parent == pid:
            return False
        pid = parent
    return False


def finite(values) -> bool:
    """What every receiver asks of the numbers it acts on."""
    return all(math.isfinite(v) and abs(v) <= MAX_MAGNITUDE for v in values)


class Stop:
    """SIGINT, SIGTERM and SIGHUP ask for a clean stop; the exit code is then 128 + it."""

    def __init__(self):
        self.signal = None
        for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(s, self._handle)

    def _handle(self, signum, _frame):
        self.signal = signum

    @property
    def requested(self) -> bool:
        return self.signal is not None


def die_with_launcher():
    """As the Rust processes do: SIGTERM when the launcher dies, and no start without it."""
    launcher = int(os.environ.get("OMNIFUZZ_LAUNCHER_PID", "0") or 0)
    if launcher == 0:
        return
    PR_SET_PDEATHSIG = 1
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    # The launcher, or an ancestor: a wrapper between it and us is no reason to refuse.
    if not descends_from(os.getppid(), launcher):
        sys.exit("the launcher (pid %d) is not among this process's ancestors: not starting" % launcher)


class Intake:
    """One input stream's rule (common/src/intake.rs): a newer epoch wins (a restarted
    plant), an older epoch or an old or repeated cycle is dropped; counts what it drops."""

    def __init__(self):
        self.epoch = None
        self.last = None
        self.rejected = 0
        self.foreign = 0

    def admit(self, epoch: int, cycle: int) -> str:
        """'restart', 'next', or 'reject'."""
        if self.epoch is not None and epoch == self.epoch:
            if cycle <= self.last:
                self.rejected += 1
                return "reject"
            self.last = cycle
            return "next"
        if self.epoch is not None and epoch < self.epoch:
            self.rejected += 1
            return "reject"
        self.epoch, self.last = epoch, cycle
        return "restart"


class Loop:
    """The loop's services in namespace `ns`, opened by a node named `<ns>.<role>`."""

    def __init__(self, ns: str, role: str):
        self.ns = ns
        self.role = role
        iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new("%s.%s" % (ns, role)))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        # What a SIGKILLed process left behind (ours, or an earlier incarnation of this
        # one) must not keep its claim.
        self.node.blocking_cleanup_dead_nodes(iox2.Duration.from_millis(500))
        self.topics = {}
        for suffix, payload in (
            ("sensor", SensorFrame),
            ("estimate", ObstacleEstimate),
            ("command", WheelCommand),
        ):
            data = (
                self.node.service_builder(iox2.ServiceName.new("%s/%s" % (ns, suffix)))
                .publish_subscribe(payload)
                .max_publishers(2)
                # The loop's own four and four taps' (omnifuzz::ipc::MAX_SUBSCRIBERS).
                .max_subscribers(8)
                .history_size(0)
                .subscriber_max_buffer_size(64)
                .enable_safe_overflow(True)
                .open_or_create()
            )
            event = (
                self.node.service_builder(iox2.ServiceName.new("%s/%s.event" % (ns, suffix)))
                .event()
                .max_notifiers(4)
                .max_listeners(8)
                .open_or_create()
            )
            self.topics[suffix] = (data, event)
        self.claims = {}

    def claim_service(self, role: str):
        if role not in self.claims:
            self.claims[role] = (
                self.node.service_builder(iox2.ServiceName.new("%s/%s.claim" % (self.ns, role)))
                .publish_subscribe(ctypes.c_uint64)
                .max_publishers(1)
                .max_subscribers(1)
                .history_size(0)
                .open_or_create()
            )
        return self.claims[role]

    def claim(self):
        """Claims this process's role: the one publisher of `<ns>/<role>.claim`, held for
        the process's life. Started by hand, this is what makes this node's publishers
        believed, and a claim someone else holds means another process fills the role.
        In a launched run the roster decides; the claim is still taken, but one an
        outsider took first does not stop the process the launcher started."""
        try:
            self._claim = self.claim_service(self.role).publisher_builder().create()
        except iox2.PublisherCreateError:
            if roster_launcher() == 0:
                sys.exit("another %s holds the claim in namespace '%s'" % (self.role, self.ns))
            print("the %s claim is held by someone the launcher did not start: ignored" % self.role,
                  file=sys.stderr)

    def subscriber(self, suffix):
        return self.topics[suffix][0].subscriber_builder().create()

    def publisher(self, suffix):
        return self.topics[suffix][0].publisher_builder().create()

    def listener(self, suffix):
        return self.topics[suffix][1].listener_builder().create()

    def notifier(self, suffix):
        return self.topics[suffix][1].notifier_builder().create()

    def claimant(self, role: str):
        """The node id of the live node that holds `role`'s claim, if any.

        The binding (0.10) lists a service's nodes but not its publishers, so this is the
        live node named `<ns>.<role>` attached to the claim service: a forger must both take
        that name and open the claim service to pass, where the Rust processes check the
        claim's publisher itself (docs/protocol.md says so)."""
        live = self.claimants(role)
        return live[0] if len(live) == 1 else None

    def claimants(self, role: str):
        """Every live node named `<ns>.<role>` attached to `role`'s claim service."""
        name = "%s.%s" % (self.ns, role)
        return [
            state._0.id.value
            for state in self.claim_service(role).nodes
            if isinstance(state, iox2.NodeState.Alive)
            and state._0.details is not None
            and state._0.details.name.as_str() == name
        ]


def launcher_pid() -> int:
    """The launcher's pid if a launcher started this process (0: started by hand)."""
    return int(os.environ.get("OMNIFUZZ_LAUNCHER_PID", "0") or 0)


def roster_launcher() -> int:
    """The launcher whose roster decides who fills each role (OMNIFUZZ_TRUST=roster), or 0:
    each role's first claimant is believed (by hand, or a run across hosts)."""
    return launcher_pid() if os.environ.get("OMNIFUZZ_TRUST") == "roster" else 0


class RosterView:
    """The launcher's roster on `<ns>/roster`, the newest one whose sample was published by
    a node of the launcher's own process (iceoryx2 records the creating pid in every node
    id, and the binding hands it over as `header.node_id.pid(ServiceType.Ipc)`). The Rust processes check
    the roster service's one publisher instead (the binding lists no publishers); checking
    each roster sample's node is the same rule, sample by sample."""

    def __init__(self, lp, launcher: int):
        self.launcher = launcher
        service = (
            lp.node.service_builder(iox2.ServiceName.new("%s/roster" % lp.ns))
            .publish_subscribe(Roster)
            .max_publishers(1)
            .max_subscribers(16)
            .history_size(1)
            .subscriber_max_buffer_size(2)
            .open()
        )
        self.subscriber = service.subscriber_builder().create()
        self.roster = None

    def current(self):
        while True:
            sample = self.subscriber.receive()
            if sample is None:
                return self.roster
            r = sample.payload().contents
            if (
                sample.header.node_id.pid(iox2.ServiceType.Ipc) == self.launcher
                and r.version == ROSTER_VERSION
                and r.launcher == self.launcher
                and (self.roster is None or r.generation > self.roster.generation)
            ):
                self.roster = Roster.from_buffer_copy(r)

    def admits(self, role: str, pid: int) -> bool:
        r = self.current()
        if r is None:
            return False
        owner = r.pids[ROLES.index(role)]
        return owner != 0 and descends_from(pid, owner)


class RosterOwner:
    """Whom to believe on one stream in a launched run: a sample's node must have been
    created by the process the launcher's roster names for `role` (or a descendant). A
    restart is followed as the roster names the new process; a node that joined while the
    role was vacant — that took the dead one's name, cleaned it up, or took its claim — is
    nobody the launcher started, and never believed. Believed nodes are cached per
    roster generation, so a sample costs a dict look-up."""

    def __init__(self, view: RosterView, role: str):
        self.view = view
        self.role = role
        self.cache = {}
        self.generation = None

    def believes(self, sample) -> bool:
        r = self.view.current()
        if r is None:
            return False
        if r.generation != self.generation:
            self.cache, self.generation = {}, r.generation
        node = sample.header.node_id
        key = node.value
        if key not in self.cache:
            self.cache[key] = self.view.admits(self.role, node.pid(iox2.ServiceType.Ipc))
        return self.cache[key]


def owner_of(lp, role: str, roster=None):
    """The rule for `role`'s stream: the launcher's roster if a launcher started us,
    the role's claimant if started by hand (the weaker rule, said on the first line)."""
    if roster is not None:
        return RosterOwner(roster, role)
    return Owner(lp, role)


class Owner:
    """Whom to believe on one stream when started by hand: the claimant of `role`, looked
    up when a sample comes from a node not believed yet (a restarted role claims anew).

    The node believed stays believed while it is alive: a forger who takes its name and
    opens the claim service makes the claimant ambiguous but does not take the stream
    over. Look-ups are at most one per `LOOKUP_NS`, so a flood of forgeries costs a node
    listing a few times a second, not one per sample."""

    LOOKUP_NS = 20_000_000

    def __init__(self, lp: Loop, role: str):
        self.lp = lp
        self.role = role
        self.node = None
        self.looked = -self.LOOKUP_NS

    def believes(self, sample) -> bool:
        node = sample.header.node_id.value
        if node == self.node:
            return True
        t = time.monotonic_ns()
        if t - self.looked < self.LOOKUP_NS:
            return False
        self.looked = t
        live = self.lp.claimants(self.role)
        if self.node in live:
            return False  # the owner lives on: this one is a second publisher
        if len(live) == 1:
            self.node = live[0]  # a (re)started claimant
        return node == self.node


def drain(subscriber, owner: Owner, intake: Intake):
    """The stream's new samples that pass the origin check, as copies."""
    out = []
    while True:
        sample = subscriber.receive()
        if sample is None:
            return out
        if not owner.believes(sample):
            intake.foreign += 1
            intake.rejected += 1
            continue
        payload = sample.payload().contents
        out.append(type(payload).from_buffer_copy(payload))


def now_ns() -> int:
    return time.monotonic_ns()
