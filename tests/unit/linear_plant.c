/* SPDX-License-Identifier: Apache-2.0 */
/* The tests' plant (linear_plant.h). */
#include <math.h>
#include <string.h>

#include "linear_plant.h"

double lp_equilibrium(const tbm_params_t *p, double w_rad_s, double load_Nm, double *x)
{
    const int n = p->n_motors;
    double num = 0.0, den = p->b_m, u;
    int i;
    /* omega_m row at rest: sum_i i_m q T_e = (b_m + sum_i i_m^2 b_i) w + T_L */
    for (i = 0; i < n; ++i) {
        const tbm_motor_params_t *m = &p->motor[i];
        const double im = p->r_m / m->r_i;
        num += im * m->q;
        den += im * im * (m->b_d * m->q * m->q + m->b_c);
    }
    u = (den * w_rad_s + load_Nm) / num;
    memset(x, 0, TBM_MAX_NX * sizeof(double));
    for (i = 0; i < n; ++i) {
        const tbm_motor_params_t *m = &p->motor[i];
        const double im = p->r_m / m->r_i;
        const double b_i = m->b_d * m->q * m->q + m->b_c;
        /* the mesh twist carries what pinion i's damping does not take */
        x[TBM_X_THETA_P(n, i)] = (m->q * u - b_i * im * w_rad_s) / m->k_t;
        x[TBM_X_OMEGA_P(n, i)] = im * w_rad_s;
    }
    x[TBM_X_OMEGA_M(n)] = w_rad_s;
    return u;
}

void lp_measure(int n_motors, const double *x, double load_Nm, double ref_rad_s, tbm_meas_t *m)
{
    int i;
    memset(m, 0, sizeof(*m));
    for (i = 0; i < n_motors; ++i) {
        m->omega_p_rad_s[i] = (tbm_real_t)x[TBM_X_OMEGA_P(n_motors, i)];
    }
    for (i = 0; i < TBM_MAX_MOTORS; ++i) {
        m->drive_torque_Nm[i] = (tbm_real_t)NAN; /* this plant measures no drive torque */
    }
    m->omega_m_rad_s = (tbm_real_t)x[TBM_X_OMEGA_M(n_motors)];
    m->load_Nm = (tbm_real_t)load_Nm;
    m->omega_ref_rad_s = (tbm_real_t)ref_rad_s;
}

void lp_step(const tbm_model_t *plant, double *x, const tbm_real_t *T_Nm, double load_Nm)
{
    const int n = plant->n_motors, nx = plant->n_x;
    double xn[TBM_MAX_NX];
    int r, c;
    for (r = 0; r < nx; ++r) {
        double s = plant->E[r] * load_Nm;
        for (c = 0; c < nx; ++c) {
            s += plant->A[r * nx + c] * x[c];
        }
        for (c = 0; c < n; ++c) {
            s += plant->B[r * n + c] * (double)T_Nm[c];
        }
        xn[r] = s;
    }
    memcpy(x, xn, (size_t)nx * sizeof(double));
}
