/* SPDX-License-Identifier: Apache-2.0 */
/*
 * The tests' plant: the library's discrete linear model (tbm_model_build) run in double, its
 * equilibrium computed here from the parameters (independently of the agent's own bumpless
 * start), and the measurements the controller gets from a state. Shared by the Unity tests.
 */
#ifndef TBM_TEST_LINEAR_PLANT_H
#define TBM_TEST_LINEAR_PLANT_H

#include "tbm/tbm.h"

/* Equilibrium of p with equal torques at omega_m = w_rad_s against load_Nm (docs/controller.md),
 * theta_m = 0, written to x (TBM_MAX_NX entries, the unused ones zero); returns the torque per
 * motor, N m. */
double lp_equilibrium(const tbm_params_t *p, double w_rad_s, double load_Nm, double *x);

/* Measurements of state x of an n-motor plant: speeds, load and reference. */
/* The measurements of state x (the drive torques: NaN, not measured). */
void lp_measure(int n_motors, const double *x, double load_Nm, double ref_rad_s, tbm_meas_t *m);

/* One sample of plant: x <- A x + B T + E load. */
void lp_step(const tbm_model_t *plant, double *x, const tbm_real_t *T_Nm, double load_Nm);

#endif /* TBM_TEST_LINEAR_PLANT_H */
