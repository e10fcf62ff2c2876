#!/usr/bin/env python3
"""A deliberately broken controller: `controller.py` that answers every frame twice,
ignores SIGTERM, steers to the scenario's first target instead of each frame's waypoint,
and believes every frame and estimate whoever sent it (no ownership check: what a
receiver that only skips an odd-looking node name amounts to, against a forger named as
the real processes). `omnifuzz conformance --role controller -- python3
broken_controller.py` must fail exactly `answers-every-frame-once`, `ignores-forged-traffic`,
`follows-the-route` and `exits-on-sigterm` (a test holds it to that); everything else it
does right.
"""

import signal
import sys

import controller

_stop_init = controller.Stop.__init__


def _deaf(self):
    _stop_init(self)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


controller.Stop.__init__ = _deaf

_law_init = controller.Law.__init__
_desired_accel = controller.Law.desired_accel


def _remembering(self, scenario, a):
    _law_init(self, scenario, a)
    t = scenario["target"]
    self.first_target = t["position"] if "position" in t else t["waypoints"][0]


controller.Law.__init__ = _remembering
# The frame's waypoint ignored: right on a single target, lost on a route.
controller.Law.desired_accel = lambda self, robot, _target, obstacle: _desired_accel(
    self, robot, self.first_target, obstacle
)


class _Anyone:
    """Believes every sample."""

    def believes(self, _sample) -> bool:
        return True


controller.owner_of = lambda _lp, _role, _roster=None: _Anyone()
sys.argv.append("--answer-twice")
sys.exit(controller.main())
