/*
 * ripjax_controller.h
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

#ifndef RIPJAX_CONTROLLER_H
#define RIPJAX_CONTROLLER_H

#include <stdint.h>

#define RIPJAX_CONTROLLER_TS 0.001 /* the sample period [s]: call a step function once every TS */
#define RIPJAX_CONTROLLER_COUNTS_PER_REV 4096 /* encoder counts per revolution */
#define RIPJAX_CONTROLLER_U_MAX 10.0 /* the voltage limit [V] the output is clipped to */

/* One controller's memory: initialise with ripjax_controller_init before the first sample (and after a pause). */
typedef struct {
    double theta_prev[2]; /* the previous sample's angles theta_1, theta_2 [rad] */
    double v[2];          /* the previous sample's rate estimates v_1, v_2 [rad/s] */
    int started;          /* 0 until the first sample after init */
} ripjax_controller_state;

void ripjax_controller_init(ripjax_controller_state *s);

/* One sample from the angles [rad] (arm, pendulum; x2 = 0 upright): the voltage [V] to apply until the next. */
double ripjax_controller_step(ripjax_controller_state *s, double theta1, double theta2);

/* One sample from the encoder counts: theta_i = q (counts_i - z_i), then ripjax_controller_step. */
double ripjax_controller_step_counts(ripjax_controller_state *s, int64_t counts1, int64_t counts2);

#endif /* RIPJAX_CONTROLLER_H */
