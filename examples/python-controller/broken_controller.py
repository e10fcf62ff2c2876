#!/usr/bin/env python3
"""A deliberately broken controller: `controller.py` that answers every frame twice and
ignores SIGTERM. `omnifuzz conformance --role controller -- python3 broken_controller.py`
must fail exactly `answers-every-frame-once` and `exits-on-sigterm` (a test holds it to
that); everything else it does right.
"""

import signal
import sys

import controller

_stop_init = controller.Stop.__init__


def _deaf(self):
    _stop_init(self)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


controller.Stop.__init__ = _deaf
sys.argv.append("--answer-twice")
sys.exit(controller.main())
