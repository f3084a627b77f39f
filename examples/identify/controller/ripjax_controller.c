/*
 * ripjax_controller.c
 * ripjax_controller: the sampled balance controller exported by ripjax 0.1.0 (ripjax export).
 * plant: examples/identify/fit/params.toml (model "furuta"): m = 0.144017, r = 0.224342, L =
 *   0.142826, g = 9.81, Je = 0.00163435, Be = 0.0849609, Km = 0.133331, Kf = 1.87391e-06, Bp =
 *   0.0026774, tau_c_arm = 0, tau_c_pend = 1.78601e-06, u_deadband = 0
 * poles: optimized (-7.84625+-7.53601j, -1.27483, -3.83558) (placed on the plant's linearisation)
 * rig: srv02-rotpen: Ts = 0.001 s, 4096 counts/rev, omega_c = 50 rad/s, |u| <= 10 V, no delay
 * K = [-0.2904040251250447, 7.83772097037665, -0.9833256095653978, 0.709019458560588]; the sampled
 *   loop's linear model has spectral radius 0.998906 (< 1: stable).
 *
 * Each sample k (every Ts seconds), from the encoder counts c1 (arm), c2 (pendulum):
 *   theta_i = q (c_i - z_i), q = 2 pi / 4096 rad/count, z = (0, 0) (the counts at x1 = 0 and at x2
 *     = 0, pendulum upright);
 *   v_i = (1 - a) v_i[k-1] + a (theta_i - theta_i[k-1]) / Ts, a = omega_c Ts / (1 + omega_c Ts)
 *     (v_i = 0 at the first sample after init);
 *   u = -(K1 (theta_1 - r1) + K2 (theta_2 - r2) + K3 (v_1 - r3) + K4 (v_2 - r4)), clip to +-u_max
 *     = 10.0 V, x_ref = r = (0.0, 0.0, 0.0, 0.0);
 *   apply u [V] from this sample to the next. Angles in rad, x2 = 0 upright; see ripjax's
 *     docs/export.md.
 */

#include "ripjax_controller.h"

static const double K[4] = {-0.2904040251250447, 7.83772097037665, -0.9833256095653978, 0.709019458560588};
static const double X_REF[4] = {0.0, 0.0, 0.0, 0.0};
static const double TS = RIPJAX_CONTROLLER_TS;
static const double A = 0.047619047619047616; /* omega_c Ts / (1 + omega_c Ts), omega_c = 50.0 rad/s */
static const double Q = 0.0015339807878856412; /* 2 pi / counts_per_rev [rad/count] */
static const int64_t Z[2] = {0, 0}; /* the counts at x1 = 0 and x2 = 0 */
static const double U_MAX = RIPJAX_CONTROLLER_U_MAX;

void ripjax_controller_init(ripjax_controller_state *s)
{
    s->theta_prev[0] = 0.0;
    s->theta_prev[1] = 0.0;
    s->v[0] = 0.0;
    s->v[1] = 0.0;
    s->started = 0;
}

double ripjax_controller_step(ripjax_controller_state *s, double theta1, double theta2)
{
    double v1, v2, u;
    if (!s->started) { /* from rest: theta[-1] = theta[0], v[-1] = 0 */
        s->theta_prev[0] = theta1;
        s->theta_prev[1] = theta2;
        s->started = 1;
    }
    v1 = (1.0 - A) * s->v[0] + A * (theta1 - s->theta_prev[0]) / TS;
    v2 = (1.0 - A) * s->v[1] + A * (theta2 - s->theta_prev[1]) / TS;
    s->theta_prev[0] = theta1;
    s->theta_prev[1] = theta2;
    s->v[0] = v1;
    s->v[1] = v2;
    u = -(K[0] * (theta1 - X_REF[0]) + K[1] * (theta2 - X_REF[1]) + K[2] * (v1 - X_REF[2]) + K[3] * (v2 - X_REF[3]));
    if (u > U_MAX) {
        u = U_MAX;
    } else if (u < -U_MAX) {
        u = -U_MAX;
    }
    return u;
}

double ripjax_controller_step_counts(ripjax_controller_state *s, int64_t counts1, int64_t counts2)
{
    return ripjax_controller_step(s, Q * (double)(counts1 - Z[0]), Q * (double)(counts2 - Z[1]));
}
