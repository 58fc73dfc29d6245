/* SPDX-License-Identifier: Apache-2.0 */
/* Plausibility of the measurements (tbm_plaus.h). */
#include <math.h>
#include <string.h>

#include "tbm/tbm_plaus.h"

tbm_err_t tbm_plaus_config_from(tbm_plaus_config_t *cfg, const tbm_params_t *p, const tbm_plaus_settings_t *s)
{
    double hold = 0.0;  /* sum i_m q T_max: cutterhead torque of all drives at T_max, N m */
    double J = 0.0;     /* rigid-body inertia at the cutterhead, kg m^2 */
    double load_max, a_m;
    tbm_err_t err;
    int i, n;

    if (cfg == NULL || p == NULL || s == NULL) {
        return TBM_ERR_NULL;
    }
    err = tbm_params_check(p);
    if (err != TBM_OK) {
        return err;
    }
    /* the ranges of the schema (tbm_settings_check) checked here too: a configuration may be made
     * without tbm_agent_settings_check */
    if (s->samples < 1 || !(s->omega_m_max_rad_s > 0.0) || !(s->load_max_Nm >= 0.0) || !(s->rate_factor >= 1.0) ||
        !(s->load_rise_s > 0.0) || !(s->cross_tol_rad_s > 0.0) || !(s->Ts_s > 0.0) ||
        !isfinite(s->omega_m_max_rad_s) || !isfinite(s->load_max_Nm) || !isfinite(s->rate_factor) ||
        !isfinite(s->cross_tol_rad_s) || !isfinite(s->Ts_s)) {
        return TBM_ERR_SETTING;
    }
    n = p->n_motors;
    memset(cfg, 0, sizeof(*cfg));
    cfg->n_motors = n;
    cfg->k_fault = s->samples;
    J = p->J_m;
    for (i = 0; i < n; ++i) {
        const tbm_motor_params_t *mp = &p->motor[i];
        const double im = p->r_m / mp->r_i; /* pinion to cutterhead ratio, as tbm_model_build */
        hold += im * mp->q * mp->T_max_Nm;
        J += im * im * (mp->J_d * mp->q * mp->q + mp->J_c);
    }
    load_max = s->load_max_Nm > 0.0 ? s->load_max_Nm : 2.0 * hold;
    a_m = (hold + load_max) / J;
    for (i = 0; i < n; ++i) {
        const double im = p->r_m / p->motor[i].r_i;
        cfg->max[i] = (tbm_real_t)(im * s->omega_m_max_rad_s);
        cfg->step[i] = (tbm_real_t)(s->rate_factor * im * a_m * s->Ts_s);
        cfg->inv_i_m[i] = (tbm_real_t)(1.0 / im);
    }
    cfg->max[TBM_PLAUS_OMEGA_M(n)] = (tbm_real_t)s->omega_m_max_rad_s;
    cfg->step[TBM_PLAUS_OMEGA_M(n)] = (tbm_real_t)(s->rate_factor * a_m * s->Ts_s + s->cross_tol_rad_s);
    cfg->max[TBM_PLAUS_LOAD(n)] = (tbm_real_t)load_max;
    cfg->step[TBM_PLAUS_LOAD(n)] = (tbm_real_t)(load_max * s->Ts_s / s->load_rise_s);
    cfg->cross_tol_rad_s = (tbm_real_t)s->cross_tol_rad_s;
    return TBM_OK;
}

void tbm_plaus_init(tbm_plaus_t *st)
{
    if (st != NULL) {
        memset(st, 0, sizeof(*st));
        st->fault_signal = -1;
    }
}

static int plaus_config_ok(const tbm_plaus_config_t *cfg)
{
    return cfg->n_motors >= 1 && cfg->n_motors <= TBM_MAX_MOTORS && cfg->k_fault >= 1;
}

static tbm_real_t abs_r(tbm_real_t v)
{
    return v < (tbm_real_t)0 ? -v : v;
}

tbm_err_t tbm_plaus_start(tbm_plaus_t *st, const tbm_plaus_config_t *cfg, const tbm_real_t *x)
{
    int i;
    if (st == NULL || cfg == NULL || x == NULL) {
        return TBM_ERR_NULL;
    }
    if (!plaus_config_ok(cfg)) {
        return TBM_ERR_SIZE;
    }
    for (i = 0; i < cfg->n_motors + 2; ++i) {
        const tbm_real_t hi = cfg->max[i];
        /* NaN-safe: a NaN fails both comparisons and becomes 0 */
        st->last[i] = x[i] > -hi ? (x[i] < hi ? x[i] : hi) : (x[i] <= -hi ? -hi : (tbm_real_t)0);
        st->held[i] = 0;
        st->cand_ok[i] = 0u;
    }
    st->fault = 0;
    st->fault_signal = -1;
    st->started = 1;
    return TBM_OK;
}

/* The verdict on signal i's sample v: 0 (good) or the TBM_PLAUS_* causes. */
static unsigned check(const tbm_plaus_t *st, const tbm_plaus_config_t *cfg, int i, tbm_real_t v)
{
    const tbm_real_t step = cfg->step[i];
    if (!(abs_r(v) <= cfg->max[i])) {
        return TBM_PLAUS_RANGE;
    }
    /* within what the signal can move since the last good value, or a step the previous
     * (rate-only) failure announced: confirmed by this sample */
    if (abs_r(v - st->last[i]) <= step * (tbm_real_t)(st->held[i] + 1) ||
        (st->cand_ok[i] && abs_r(v - st->cand[i]) <= step)) {
        return 0u;
    }
    return TBM_PLAUS_RATE;
}

/* Book the verdict of signal i: hold or take the value, count, run and candidate. */
static tbm_real_t book(tbm_plaus_t *st, int i, tbm_real_t v, unsigned cause)
{
    if (cause == 0u) {
        st->last[i] = v;
        st->held[i] = 0;
        st->cand_ok[i] = 0u;
        return v;
    }
    st->held[i]++;
    st->rejected[i]++;
    st->rejected_total++;
    st->last_cause[i] = (unsigned char)cause;
    /* only a value that failed the rate check alone may be a real step to confirm */
    st->cand_ok[i] = cause == TBM_PLAUS_RATE ? 1u : 0u;
    st->cand[i] = v;
    return st->last[i];
}

tbm_err_t tbm_plaus_filter(tbm_plaus_t *st, const tbm_plaus_config_t *cfg, const tbm_real_t *x, tbm_real_t *y)
{
    tbm_real_t v[TBM_PLAUS_MAX_SIGNALS];
    tbm_real_t mean = (tbm_real_t)0;
    unsigned cause;
    int i, n, om, was_fault;
    tbm_err_t err;

    if (st == NULL || cfg == NULL || x == NULL || y == NULL) {
        return TBM_ERR_NULL;
    }
    if (!plaus_config_ok(cfg)) {
        return TBM_ERR_SIZE;
    }
    n = cfg->n_motors;
    om = TBM_PLAUS_OMEGA_M(n);
    if (!st->started) {
        err = tbm_plaus_start(st, cfg, x);
        if (err != TBM_OK) {
            return err;
        }
    }
    memcpy(v, x, (size_t)(n + 2) * sizeof(tbm_real_t)); /* y may be x */
    /* the pinion speeds and the load first: the cross check of omega_m uses the pinions' output */
    for (i = 0; i < n + 2; ++i) {
        if (i != om) {
            y[i] = book(st, i, v[i], check(st, cfg, i, v[i]));
        }
    }
    for (i = 0; i < n; ++i) {
        mean += y[i] * cfg->inv_i_m[i];
    }
    mean /= (tbm_real_t)n;
    cause = check(st, cfg, om, v[om]);
    if (!(abs_r(v[om] - mean) <= cfg->cross_tol_rad_s)) {
        cause |= TBM_PLAUS_CROSS;
    }
    y[om] = book(st, om, v[om], cause);

    was_fault = st->fault;
    st->fault = 0;
    st->fault_signal = -1;
    for (i = 0; i < n + 2; ++i) {
        if (st->held[i] >= cfg->k_fault) {
            if (!st->fault) {
                st->fault_signal = i;
            }
            st->fault = 1;
        }
    }
    if (st->fault && !was_fault) {
        st->fault_events++;
    }
    return TBM_OK;
}
