"""The controller as a Python module (issue 21): ``NAME.py``, pure Python (no NumPy, no import at all).

It holds the numbers of the :class:`~ripjax.export.controller.ControllerSpec` as module constants
(written with ``repr``: the same doubles) and a class ``Controller`` whose ``step(theta1, theta2)`` and
``step_counts(counts1, counts2)`` return the voltage of one sample, by the equations of
:mod:`ripjax.export.controller` in the order of ripjax's rig loop (and of the exported C).
"""

from __future__ import annotations

from .controller import ControllerSpec, header_lines

__all__ = ["python_file"]


def python_file(spec: ControllerSpec, name: str) -> dict:
    """``{"NAME.py": text}``: the controller ``spec`` as a dependency-free Python module."""
    doc = "\n".join(line.rstrip() for line in header_lines(spec, name)).replace("\\", "\\\\").replace('"""', "'''")
    clip = ("        if u > U_MAX:\n            u = U_MAX\n        elif u < -U_MAX:\n            u = -U_MAX\n"
            if spec.u_max is not None else "        # no voltage limit: not clipped\n")
    text = f'''"""{doc}

Use: ``c = Controller()``, then once every ``TS`` seconds ``u = c.step(theta1, theta2)`` (angles in rad) or
``u = c.step_counts(counts1, counts2)`` (encoder counts); ``c.reset()`` before starting again.
"""

K = ({", ".join(repr(float(k)) for k in spec.K)})
"""The gain: u = -K (xhat - X_REF)."""
TS = {spec.Ts!r}
"""The sample period [s]."""
COUNTS_PER_REV = {int(spec.counts_per_rev)}
Q = {spec.q!r}
"""2 pi / COUNTS_PER_REV [rad/count]."""
OMEGA_C = {spec.omega_c!r}
"""The rate filter's cut-off [rad/s]."""
A = {spec.a!r}
"""The rate filter's coefficient OMEGA_C TS / (1 + OMEGA_C TS)."""
U_MAX = {None if spec.u_max is None else float(spec.u_max)!r}
"""The voltage limit [V] (None: no clip)."""
X_REF = ({", ".join(repr(float(v)) for v in spec.x_ref)})
"""The reference (x1, x2, x3, x4) [rad, rad, rad/s, rad/s]."""
COUNTS_AT_ZERO = ({int(spec.counts_at_zero[0])}, {int(spec.counts_at_zero[1])})
"""The arm's and the pendulum's count at x1 = 0 and x2 = 0 (upright)."""


class Controller:
    """One controller's memory: the previous sample's angles and rate estimates."""

    def __init__(self):
        self.reset()

    def reset(self):
        """Start again from rest: the next sample's rate estimates are 0."""
        self.started = False
        self.theta_prev = [0.0, 0.0]
        self.v = [0.0, 0.0]

    def step(self, theta1, theta2):
        """One sample from the angles [rad] (arm, pendulum; x2 = 0 upright): the voltage [V] until the next."""
        theta1, theta2 = float(theta1), float(theta2)
        if not self.started:
            self.theta_prev = [theta1, theta2]
            self.started = True
        v1 = (1.0 - A) * self.v[0] + A * (theta1 - self.theta_prev[0]) / TS
        v2 = (1.0 - A) * self.v[1] + A * (theta2 - self.theta_prev[1]) / TS
        self.theta_prev = [theta1, theta2]
        self.v = [v1, v2]
        u = -(K[0] * (theta1 - X_REF[0]) + K[1] * (theta2 - X_REF[1]) + K[2] * (v1 - X_REF[2])
              + K[3] * (v2 - X_REF[3]))
{clip}        return u

    def step_counts(self, counts1, counts2):
        """One sample from the encoder counts: theta_i = Q (counts_i - COUNTS_AT_ZERO[i]), then step."""
        return self.step(Q * (int(counts1) - COUNTS_AT_ZERO[0]), Q * (int(counts2) - COUNTS_AT_ZERO[1]))
'''
    return {f"{name}.py": text}
