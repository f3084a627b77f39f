"""The controller as MATLAB / Octave functions (issue 21): ``NAME.m`` (angles) and ``NAME_counts.m``.

``[u, state] = NAME(theta1, theta2, state)`` returns the voltage of one sample and the controller's
memory for the next call (``state = []`` at the first sample: the rate estimates start at 0); the
numbers of the :class:`~ripjax.export.controller.ControllerSpec` are written with ``repr`` (the same
doubles) and the equations of :mod:`ripjax.export.controller` are evaluated in the order of ripjax's rig
loop.  ``NAME_counts(counts1, counts2, state)`` converts encoder counts to angles first.
"""

from __future__ import annotations

from .controller import ControllerSpec, header_lines

__all__ = ["matlab_files"]


def _comment(spec: ControllerSpec, name: str) -> str:
    return "\n".join(("%   " + line).rstrip() for line in header_lines(spec, name))


def matlab_files(spec: ControllerSpec, name: str) -> dict:
    """``{"NAME.m": text, "NAME_counts.m": text}``: the controller ``spec`` as MATLAB functions."""
    r = lambda v: repr(float(v))  # noqa: E731
    if spec.u_max is not None:
        m = r(spec.u_max)
        clip = f"if u > {m}\n    u = {m};\nelseif u < -{m}\n    u = -{m};\nend\n"
    else:
        clip = "% no voltage limit: not clipped\n"
    K = "; ".join(r(k) for k in spec.K)
    xr = "; ".join(r(v) for v in spec.x_ref)
    angles = f"""function [u, state] = {name}(theta1, theta2, state)
%{name.upper()}  One sample of the balance controller: [u, state] = {name}(theta1, theta2, state).
%   theta1, theta2: the arm and pendulum angles [rad] (x2 = 0 upright); state: [] at the first sample,
%   then what the previous call returned. u: the voltage [V] to apply until the next sample, Ts = {r(spec.Ts)} s.
%
{_comment(spec, name)}
K = [{K}];
X_REF = [{xr}];
TS = {r(spec.Ts)};
A = {r(spec.a)};
if isempty(state)
    state = struct('theta_prev', [theta1, theta2], 'v', [0, 0]);
end
v1 = (1 - A) * state.v(1) + A * (theta1 - state.theta_prev(1)) / TS;
v2 = (1 - A) * state.v(2) + A * (theta2 - state.theta_prev(2)) / TS;
state.theta_prev = [theta1, theta2];
state.v = [v1, v2];
u = -(K(1) * (theta1 - X_REF(1)) + K(2) * (theta2 - X_REF(2)) + K(3) * (v1 - X_REF(3)) + K(4) * (v2 - X_REF(4)));
{clip}end
"""
    counts = f"""function [u, state] = {name}_counts(counts1, counts2, state)
%{name.upper()}_COUNTS  One sample from the encoder counts: theta_i = Q (counts_i - Z_i), then {name}.
%   Q = 2 pi / {int(spec.counts_per_rev)} rad/count; Z = the counts at x1 = 0 and x2 = 0 (pendulum upright).
Q = {r(spec.q)};
Z = [{int(spec.counts_at_zero[0])}, {int(spec.counts_at_zero[1])}];
[u, state] = {name}(Q * (double(counts1) - Z(1)), Q * (double(counts2) - Z(2)), state);
end
"""
    return {f"{name}.m": angles, f"{name}_counts.m": counts}
