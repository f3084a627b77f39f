"""The controller as C (issue 21): ``NAME.h`` and ``NAME.c``, C99, no allocation, no libc or libm call.

The header declares the state (two previous angles, two rate estimates, a started flag), ``NAME_init``,
``NAME_step(state, theta1, theta2)`` (angles in rad) and ``NAME_step_counts(state, counts1, counts2)``
(encoder counts, ``int64_t``), each returning the voltage of this sample; the source holds the numbers of
the :class:`~ripjax.export.controller.ControllerSpec` as ``static const`` doubles written with ``repr``
(17 significant digits at most, so each is the same double as in ripjax) and evaluates the equations of
:mod:`ripjax.export.controller` in the order ripjax's rig loop does, so that compiled without FMA
contraction (``-ffp-contract=off``; x86-64 without ``-march`` has none) it returns ripjax's voltages to
the last bits.
"""

from __future__ import annotations

from .controller import ControllerSpec, header_lines

__all__ = ["c_files"]


def _comment(spec: ControllerSpec, name: str, what: str) -> str:
    lines = [f"{name}.{what}"] + header_lines(spec, name)
    body = "\n".join((" * " + line).rstrip() for line in lines).replace("*/", "* /")
    return f"/*\n{body}\n */\n"


def _d(v: float) -> str:
    """A C double literal of exactly ``v`` (``repr`` round-trips; C reads it to the nearest double)."""
    r = repr(float(v))
    return r if any(c in r for c in ".eE") else r + ".0"


def c_files(spec: ControllerSpec, name: str) -> dict:
    """``{"NAME.h": text, "NAME.c": text}``: the controller ``spec`` as C, its functions prefixed ``NAME_``."""
    return {f"{name}.h": _header(spec, name), f"{name}.c": _source(spec, name)}


def _header(spec: ControllerSpec, name: str) -> str:
    """``NAME.h``: the constants, the state struct and the three functions' declarations."""
    up = name.upper()
    clip = spec.u_max is not None
    umax_macro = (f"#define {up}_U_MAX {_d(spec.u_max)} /* the voltage limit [V] the output is clipped to */\n"
                  if clip else f"/* {up}_U_MAX: none (the design has no voltage limit; the output is not clipped) */\n")
    header = f"""{_comment(spec, name, "h")}
#ifndef {up}_H
#define {up}_H

#include <stdint.h>

#define {up}_TS {_d(spec.Ts)} /* the sample period [s]: call a step function once every TS */
#define {up}_COUNTS_PER_REV {int(spec.counts_per_rev)} /* encoder counts per revolution */
{umax_macro}
/* One controller's memory: initialise with {name}_init before the first sample (and after a pause). */
typedef struct {{
    double theta_prev[2]; /* the previous sample's angles theta_1, theta_2 [rad] */
    double v[2];          /* the previous sample's rate estimates v_1, v_2 [rad/s] */
    int started;          /* 0 until the first sample after init */
}} {name}_state;

void {name}_init({name}_state *s);

/* One sample from the angles [rad] (arm, pendulum; x2 = 0 upright): the voltage [V] to apply until the next. */
double {name}_step({name}_state *s, double theta1, double theta2);

/* One sample from the encoder counts: theta_i = q (counts_i - z_i), then {name}_step. */
double {name}_step_counts({name}_state *s, int64_t counts1, int64_t counts2);

#endif /* {up}_H */
"""
    return header


def _source(spec: ControllerSpec, name: str) -> str:
    """``NAME.c``: the gain, the filter, the clip and the step functions (no allocation, no libm)."""
    up = name.upper()
    clip = spec.u_max is not None
    r = spec.x_ref
    z1, z2 = (int(v) for v in spec.counts_at_zero)
    law = ("-(K[0] * (theta1 - X_REF[0]) + K[1] * (theta2 - X_REF[1]) + K[2] * (v1 - X_REF[2]) "
           "+ K[3] * (v2 - X_REF[3]))")
    clip_code = ("    if (u > U_MAX) {\n        u = U_MAX;\n    } else if (u < -U_MAX) {\n        u = -U_MAX;\n    }\n"
                 if clip else "    /* no voltage limit: not clipped */\n")
    umax_const = f"static const double U_MAX = {up}_U_MAX;\n" if clip else ""
    source = f"""{_comment(spec, name, "c")}
#include "{name}.h"

static const double K[4] = {{{", ".join(_d(k) for k in spec.K)}}};
static const double X_REF[4] = {{{", ".join(_d(v) for v in r)}}};
static const double TS = {up}_TS;
static const double A = {_d(spec.a)}; /* omega_c Ts / (1 + omega_c Ts), omega_c = {_d(spec.omega_c)} rad/s */
static const double Q = {_d(spec.q)}; /* 2 pi / counts_per_rev [rad/count] */
static const int64_t Z[2] = {{{z1}, {z2}}}; /* the counts at x1 = 0 and x2 = 0 */
{umax_const}
void {name}_init({name}_state *s)
{{
    s->theta_prev[0] = 0.0;
    s->theta_prev[1] = 0.0;
    s->v[0] = 0.0;
    s->v[1] = 0.0;
    s->started = 0;
}}

double {name}_step({name}_state *s, double theta1, double theta2)
{{
    double v1, v2, u;
    if (!s->started) {{ /* from rest: theta[-1] = theta[0], v[-1] = 0 */
        s->theta_prev[0] = theta1;
        s->theta_prev[1] = theta2;
        s->started = 1;
    }}
    v1 = (1.0 - A) * s->v[0] + A * (theta1 - s->theta_prev[0]) / TS;
    v2 = (1.0 - A) * s->v[1] + A * (theta2 - s->theta_prev[1]) / TS;
    s->theta_prev[0] = theta1;
    s->theta_prev[1] = theta2;
    s->v[0] = v1;
    s->v[1] = v2;
    u = {law};
{clip_code}    return u;
}}

double {name}_step_counts({name}_state *s, int64_t counts1, int64_t counts2)
{{
    return {name}_step(s, Q * (double)(counts1 - Z[0]), Q * (double)(counts2 - Z[1]));
}}
"""
    return source
