/* SPDX-License-Identifier: Apache-2.0 */
/* MPC agent of the sequential-and-iterative distributed controller. */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <string.h>
#include "tbm/tbm_agent.h"
#include "tbm/tbm_settings.h"
#include "tbm_agent_impl.h"
#include "tbm_linalg.h"

/* The private definitions must fit the public storage, without wasting more than 64 bytes of it
 * (a negative array size fails the build; C99 has no static_assert). */
typedef char tbm_cache_fits_[(sizeof(tbm_agent_cache_t) <= TBM_AGENT_CACHE_BYTES &&
                              TBM_AGENT_CACHE_BYTES - sizeof(tbm_agent_cache_t) < 64u) ? 1 : -1];
typedef char tbm_work_fits_[(sizeof(tbm_agent_work_t) <= sizeof(((tbm_agent_t *)0)->work) &&
                             sizeof(((tbm_agent_t *)0)->work) - sizeof(tbm_agent_work_t) < 64u) ? 1 : -1];

/* The workspace lives in the agent's opaque storage and the cache in the caller's
 * tbm_agent_cache_mem_t (the storage is only ever accessed through these types, as FreeRTOS's
 * static-allocation dummies are). */
static tbm_agent_work_t *work_of(tbm_agent_t *a)
{
    return (tbm_agent_work_t *)(void *)a->work.bytes;
}

static const tbm_agent_work_t *cwork_of(const tbm_agent_t *a)
{
    return (const tbm_agent_work_t *)(const void *)a->work.bytes;
}

/* An agent is usable once built: the state is valid and the cache attached. */
static int built(const tbm_agent_t *a)
{
    const tbm_agent_state_t st = cwork_of(a)->state;
    return a->cache != NULL && (st == TBM_AGENT_BUILT || st == TBM_AGENT_READY || st == TBM_AGENT_IN_SAMPLE);
}

/* Riccati recursion of the terminal cost: stop when the largest change of P is below this share
 * of its largest entry; the slow speed mode (tau ~ 9 s at Ts = 10 ms) needs a few thousand steps. */
#define RICCATI_TOL 1e-11
#define RICCATI_MAX_STEPS 200000

/* The start of f0 = F p (tbm_la_gemv adds to a vector). */
static const tbm_real_t zero_nz[TBM_MAX_NZ];

tbm_err_t tbm_agent_settings_default(tbm_agent_settings_t *s, int n_motors, int n_agents, tbm_mode_t mode)
{
    int i;
    if (s == NULL) {
        return TBM_ERR_NULL;
    }
    if ((unsigned)mode >= (unsigned)TBM_MODE_COUNT_) {
        return TBM_ERR_MODE;
    }
    if (mode == TBM_MODE_CENTRALIZED) {
        n_agents = 1;
    }
    if (n_motors < 1 || n_motors > TBM_MAX_MOTORS || n_agents < 1 || n_agents > TBM_MAX_AGENTS) {
        return TBM_ERR_SIZE;
    }
    if (n_agents > n_motors) {
        return TBM_ERR_PARTITION;
    }
    memset(s, 0, sizeof(*s));
    s->mode = mode;
    s->n_agents = n_agents;
    for (i = 0; i < n_motors; ++i) {
        s->agent_of_motor[i] = (i * n_agents) / n_motors;
    }
    return tbm_settings_reset(s); /* every setting's default, from the schema */
}

tbm_err_t tbm_agent_settings_check(const tbm_agent_settings_t *s, int n_motors)
{
    int i, start;
    int count[TBM_MAX_AGENTS];
    tbm_err_t err;
    if (s == NULL) {
        return TBM_ERR_NULL;
    }
    if ((unsigned)s->mode >= (unsigned)TBM_MODE_COUNT_) {
        return TBM_ERR_MODE;
    }
    if (n_motors < 1 || n_motors > TBM_MAX_MOTORS) {
        return TBM_ERR_SIZE;
    }
    if (s->n_agents < 1 || s->n_agents > TBM_MAX_AGENTS || s->n_agents > n_motors) {
        return TBM_ERR_PARTITION;
    }
    if (s->mode == TBM_MODE_CENTRALIZED && s->n_agents != 1) {
        return TBM_ERR_PARTITION;
    }
    memset(count, 0, sizeof(count));
    for (i = 0; i < n_motors; ++i) {
        if (s->agent_of_motor[i] < 0 || s->agent_of_motor[i] >= s->n_agents) {
            return TBM_ERR_PARTITION;
        }
        count[s->agent_of_motor[i]]++;
    }
    for (i = 0; i < s->n_agents; ++i) {
        if (count[i] == 0) {
            return TBM_ERR_PARTITION;
        }
    }
    /* every setting within its range (the schema's: Ts, horizon, blocks, weights, solver, ...) */
    err = tbm_settings_check(s, NULL);
    if (err != TBM_OK) {
        return err;
    }
    /* the rules between settings */
    start = 0;
    for (i = 0; i < s->n_blocks; ++i) {
        start += s->block_len[i];
    }
    if (start > s->horizon) {
        return TBM_ERR_HORIZON;
    }
    for (i = 0; i < s->n_agents; ++i) {
        if (count[i] * s->n_blocks > TBM_MAX_NZ) {
            return TBM_ERR_SIZE;
        }
    }
    if (s->qp_iterations == 0 && s->qp_max_iterations < 1) {
        return TBM_ERR_SETTING; /* the bound's cap is used */
    }
    return TBM_OK;
}

/* ---- initialisation ------------------------------------------------------------------------ */

/* Column layout of one cost row v over [U (n_u); p (n_p)], p = [x, u(k-1) (N m), T_L, d_p, d_m]:
 * d_p,i is the correction of pinion speed i, d_m the correction of omega_m minus the reference. */
typedef struct {
    int n, nx, nu, np, ncol;
    int px, pu, pl, pdp, pdm;
} layout_t;

static layout_t make_layout(int n, int nx, int nu)
{
    layout_t l;
    l.n = n;
    l.nx = nx;
    l.nu = nu;
    l.px = nu;
    l.pu = l.px + nx;
    l.pl = l.pu + n;
    l.pdp = l.pl + 1;
    l.pdm = l.pdp + n;
    l.np = l.pdm + 1 - nu;
    l.ncol = nu + l.np;
    return l;
}

/* rows[r] += 2 w v[own r] v for every own variable r that the row touches. */
static void accumulate(tbm_agent_build_t *b, const tbm_agent_cache_t *c, const layout_t *l, const double *v,
                       double w)
{
    int r, j;
    for (r = 0; r < c->n_z; ++r) {
        const double vr = v[c->offset + r];
        double *row;
        double g;
        if (vr == 0.0) {
            continue;
        }
        row = b->rows + (long)r * l->ncol;
        g = 2.0 * w * vr;
        for (j = 0; j < l->ncol; ++j) {
            row[j] += g * v[j];
        }
    }
}

/* Equilibrium of this agent's model with torque u (N m) on every visible motor and load T_L
 * (N m): omega_m = (u sum_vis i_m q - T_L) / ss_den, twists from the pinion balance
 * q u - b_i i_m omega_m - k_t d = 0. Writes x (gauge theta_m = 0). */
static void equilibrium(const tbm_agent_cache_t *c, tbm_real_t u, tbm_real_t load, tbm_real_t *x)
{
    const int n = c->n_motors;
    tbm_real_t num = (tbm_real_t)0;
    tbm_real_t w;
    int i;
    for (i = 0; i < n; ++i) {
        num += c->visible[i] ? c->ss_num[i] : (tbm_real_t)0;
    }
    w = (u * num - load) / c->ss_den;
    for (i = 0; i < n; ++i) {
        const tbm_real_t ui = c->visible[i] ? u : (tbm_real_t)0;
        x[TBM_X_THETA_P(n, i)] = c->ss_twist_u[i] * ui - c->ss_twist_w[i] * w;
        x[TBM_X_OMEGA_P(n, i)] = c->i_m[i] * w;
    }
    x[TBM_X_THETA_M(n)] = (tbm_real_t)0;
    x[TBM_X_OMEGA_M(n)] = w;
}

/* Sum of i_m q over the visible motors (all = 0) or over all motors (all = 1). */
static tbm_real_t torque_gain(const tbm_agent_cache_t *c, int all)
{
    tbm_real_t num = (tbm_real_t)0;
    int i;
    for (i = 0; i < c->n_motors; ++i) {
        if (all || c->visible[i]) {
            num += c->ss_num[i];
        }
    }
    return num;
}

/*
 * Terminal weight (37): the discrete Riccati recursion on the twist coordinates
 * r = [d_1..n, omega_p, omega_m] (x without the unobservable common rotation), stage weights
 * Q = Qy c c' on omega_m and R = R I + w_share (I - 1 1'/n_vis) on the scaled torques, then
 * P_x = T' P_r T with r = T x. Writes b->P (n_x x n_x).
 */
static tbm_err_t terminal_weight(tbm_agent_build_t *b, const tbm_agent_cache_t *c, const tbm_agent_settings_t *s)
{
    const int n = c->n_motors;
    const int nx = c->n_x;
    const int nr = nx - 1;
    const tbm_model_t *m = &b->model;
    double *Ar = b->R1;
    double *Pr = b->R2;
    double *tmp = b->R3;
    double *PA = b->R4;                      /* nr x nr */
    double *Pn = b->R5;                      /* nr x nr */
    double *Br = b->RB[0];                   /* nr x n */
    double *PB = b->RB[1];                   /* nr x n */
    double *G = b->RG;                       /* n x n */
    double *K = b->RK;                       /* n x nr: G^-1 B' P A */
    int nvis = 0;
    int i, j, step;

    for (i = 0; i < n; ++i) {
        nvis += c->visible[i];
    }
    /* Ar = T A S: S embeds r with theta_m = 0 (column theta_m dropped), T forms the twists. */
    for (i = 0; i < nr; ++i) {
        const int xi = i < n ? i : i + 1;
        for (j = 0; j < nr; ++j) {
            const int xj = j < n ? j : j + 1;
            double v = m->A[xi * nx + xj];
            if (i < n) {
                v -= m->i_m[i] * m->A[TBM_X_THETA_M(n) * nx + xj];
            }
            Ar[i * nr + j] = v;
        }
        for (j = 0; j < n; ++j) {
            double v = 0.0;
            if (c->visible[j]) {
                v = m->B[xi * n + j];
                if (i < n) {
                    v -= m->i_m[i] * m->B[TBM_X_THETA_M(n) * n + j];
                }
                v *= (double)c->T_max_Nm[j];
            }
            Br[i * n + j] = v;
        }
    }
    memset(Pr, 0, (size_t)nr * (size_t)nr * sizeof(double));
    Pr[(nr - 1) * nr + (nr - 1)] = s->q_track;
    for (step = 0; step < RICCATI_MAX_STEPS; ++step) {
        double dmax = 0.0;
        double pmax = 0.0;
        /* PB = P B, G = R + B' P B, PA = P A, K = G^-1 B' P A. */
        tbm_la_matmul(PB, Pr, Br, nr, nr, n);
        tbm_la_matmul_tn(G, Br, PB, nr, n, n);
        for (i = 0; i < n; ++i) {
            for (j = 0; j < n; ++j) {
                double r = (i == j) ? s->r_du : 0.0;
                if (c->visible[i] && c->visible[j]) {
                    r += s->w_share * ((i == j ? 1.0 : 0.0) - 1.0 / (double)nvis);
                } else if (i == j) {
                    r += 1.0; /* invisible motors: inputs are zero, keep G regular */
                }
                G[i * n + j] += r;
            }
        }
        if (tbm_la_cholesky(G, n) != 0) {
            return TBM_ERR_NOT_CONVEX;
        }
        tbm_la_matmul(PA, Pr, Ar, nr, nr, nr);
        tbm_la_matmul_tn(K, Br, PA, nr, n, nr);
        tbm_la_chol_solve(G, n, K, nr);
        /* P+ = Q + A' P (A - B K) */
        tbm_la_matmul(tmp, Br, K, nr, n, nr);
        for (i = 0; i < nr * nr; ++i) {
            tmp[i] = Ar[i] - tmp[i];
        }
        tbm_la_matmul(Pn, Pr, tmp, nr, nr, nr);
        tbm_la_matmul_tn(tmp, Ar, Pn, nr, nr, nr);
        tmp[(nr - 1) * nr + (nr - 1)] += s->q_track;
        for (i = 0; i < nr; ++i) {
            for (j = 0; j < nr; ++j) {
                /* keep P exactly symmetric */
                const double v = 0.5 * (tmp[i * nr + j] + tmp[j * nr + i]);
                const double d = fabs(v - Pr[i * nr + j]);
                Pn[i * nr + j] = v;
                if (d > dmax) {
                    dmax = d;
                }
                if (fabs(v) > pmax) {
                    pmax = fabs(v);
                }
            }
        }
        memcpy(Pr, Pn, (size_t)nr * (size_t)nr * sizeof(double));
        if (!tbm_la_finite(Pr, nr * nr)) {
            return TBM_ERR_NUMERIC;
        }
        if (dmax <= RICCATI_TOL * pmax) {
            break;
        }
    }
    if (step == RICCATI_MAX_STEPS) {
        return TBM_ERR_NUMERIC;
    }
    /* P_x = T' P_r T; T maps x to r: r_i = x_i - i_m,i theta_m (i < n), r_j = x_{j+1} otherwise. */
    memset(b->P, 0, (size_t)nx * (size_t)nx * sizeof(double));
    for (i = 0; i < nr; ++i) {
        for (j = 0; j < nr; ++j) {
            const double v = Pr[i * nr + j];
            const int xi = i < n ? i : i + 1;
            const int xj = j < n ? j : j + 1;
            const double ti = i < n ? -m->i_m[i] : 0.0;
            const double tj = j < n ? -m->i_m[j] : 0.0;
            b->P[xi * nx + xj] += v;
            b->P[xi * nx + TBM_X_THETA_M(n)] += v * tj;
            b->P[TBM_X_THETA_M(n) * nx + xj] += ti * v;
            b->P[TBM_X_THETA_M(n) * nx + TBM_X_THETA_M(n)] += ti * v * tj;
        }
    }
    return TBM_OK;
}

/* Block of horizon step t (0-based): the last block extends to the end of the horizon. */
static int block_of(const tbm_agent_settings_t *s, int t)
{
    int b, start = 0;
    for (b = 0; b < s->n_blocks - 1; ++b) {
        start += s->block_len[b];
        if (t < start) {
            return b;
        }
    }
    return s->n_blocks - 1;
}

static tbm_err_t build_cost(tbm_agent_cache_t *c, const tbm_agent_settings_t *s, tbm_agent_build_t *b)
{
    const tbm_model_t *m = &b->model;
    const int n = c->n_motors;
    const int nx = c->n_x;
    const int nu = c->n_u;
    const int N = s->n_blocks;
    const layout_t l = make_layout(n, nx, nu);
    const int nzc = nx + nu + 1;   /* Z columns: x0, U, T_L (column-major, nx each) */
    const int om = TBM_X_OMEGA_M(n);
    double *Z = b->Z;
    double *v = b->v;
    double *tmpx = b->R3;
    double xs_w[TBM_MAX_NX];
    double xs_l[TBM_MAX_NX];
    int block_start[TBM_MAX_BLOCKS];
    int nvis = 0;
    int t, j, i, r, blk;
    tbm_err_t err;

    memset(b->rows, 0, (size_t)c->n_z * (size_t)l.ncol * sizeof(double));
    memset(Z, 0, (size_t)nx * (size_t)nzc * sizeof(double));
    for (i = 0; i < nx; ++i) {
        Z[(long)i * nx + i] = 1.0;
    }
    for (i = 0; i < n; ++i) {
        nvis += c->visible[i];
    }
    block_start[0] = 0;
    for (blk = 1; blk < N; ++blk) {
        block_start[blk] = block_start[blk - 1] + s->block_len[blk - 1];
    }
    if (s->terminal_cost) {
        err = terminal_weight(b, c, s);
        if (err != TBM_OK) {
            return err;
        }
        /* x_ss = S_w w* + S_L T_L with w* = -d_m (reference minus correction): the model's
         * equilibrium at w* with equal torque (ss_den w* + T_L) / sum_vis i_m q. */
        tbm_real_t xr[TBM_MAX_NX];
        equilibrium(c, c->ss_den / torque_gain(c, 0), (tbm_real_t)0, xr);
        for (i = 0; i < nx; ++i) {
            xs_w[i] = (double)xr[i];
        }
        equilibrium(c, (tbm_real_t)1 / torque_gain(c, 0), (tbm_real_t)1, xr);
        for (i = 0; i < nx; ++i) {
            xs_l[i] = (double)xr[i];
        }
    }

    for (t = 1; t <= s->horizon; ++t) {
        const int bt = block_of(s, t - 1);
        /* Z <- A Z + injection of the inputs active at step t-1. */
        for (j = 0; j < nzc; ++j) {
            double *zj = Z + (long)j * nx;
            int active = 0;
            if (j >= nx && j < nx + nu) {
                const int g = j - nx;
                if (!c->visible[c->u_motor[g]] || block_start[c->u_block[g]] >= t) {
                    continue; /* response still identically zero */
                }
            }
            for (i = 0; i < nx; ++i) {
                double sacc = 0.0;
                const double *ai = m->A + (long)i * nx;
                for (r = 0; r < nx; ++r) {
                    sacc += ai[r] * zj[r];
                }
                tmpx[i] = sacc;
            }
            if (j >= nx && j < nx + nu) {
                const int g = j - nx;
                active = c->u_block[g] == bt;
                if (active) {
                    const int mot = c->u_motor[g];
                    for (i = 0; i < nx; ++i) {
                        tmpx[i] += m->B[(long)i * n + mot] * (double)c->T_max_Nm[mot];
                    }
                }
            } else if (j == nx + nu) {
                for (i = 0; i < nx; ++i) {
                    tmpx[i] += m->E[i];
                }
            }
            memcpy(zj, tmpx, (size_t)nx * sizeof(double));
        }
        /* Tracking: Qy (omega_m + d_m)^2, d_m = correction - reference. */
        memset(v, 0, (size_t)l.ncol * sizeof(double));
        for (j = 0; j < nu; ++j) {
            v[j] = Z[(long)(nx + j) * nx + om];
        }
        for (j = 0; j < nx; ++j) {
            v[l.px + j] = Z[(long)j * nx + om];
        }
        v[l.pl] = Z[(long)(nx + nu) * nx + om];
        v[l.pdm] = 1.0;
        accumulate(b, c, &l, v, s->q_track);
        /* Motor-speed synchronisation: (omega_p,m + d_p,m)/i_m,m minus the visible mean. */
        if (s->w_sync > 0.0) {
            int mm;
            for (mm = 0; mm < n; ++mm) {
                if (!c->visible[mm]) {
                    continue;
                }
                memset(v, 0, (size_t)l.ncol * sizeof(double));
                for (i = 0; i < n; ++i) {
                    double coef;
                    const int oi = TBM_X_OMEGA_P(n, i);
                    if (!c->visible[i]) {
                        continue;
                    }
                    coef = ((i == mm ? 1.0 : 0.0) - 1.0 / (double)nvis) / m->i_m[i];
                    for (j = 0; j < nzc; ++j) {
                        const double zv = Z[(long)j * nx + oi] * coef;
                        if (j < nx) {
                            v[l.px + j] += zv;
                        } else if (j < nx + nu) {
                            v[j - nx] += zv;
                        } else {
                            v[l.pl] += zv;
                        }
                    }
                    v[l.pdp + i] += coef;
                }
                accumulate(b, c, &l, v, s->w_sync);
            }
        }
    }

    /* Terminal cost: (x_Hp - x_ss)' P (x_Hp - x_ss), rows T = x_Hp - x_ss over the columns. */
    if (s->terminal_cost) {
        double *T = b->T;
        memset(T, 0, (size_t)nx * (size_t)l.ncol * sizeof(double));
        for (i = 0; i < nx; ++i) {
            double *ti = T + (long)i * l.ncol;
            for (j = 0; j < nu; ++j) {
                ti[j] = Z[(long)(nx + j) * nx + i];
            }
            for (j = 0; j < nx; ++j) {
                ti[l.px + j] = Z[(long)j * nx + i];
            }
            ti[l.pl] = Z[(long)(nx + nu) * nx + i] - xs_l[i];
            ti[l.pdm] = xs_w[i];
        }
        /* rows[r] += 2 sum_ij T[i][own r] P_ij T[j][:] */
        for (r = 0; r < c->n_z; ++r) {
            double *row = b->rows + (long)r * l.ncol;
            for (i = 0; i < nx; ++i) {
                const double tir = T[(long)i * l.ncol + c->offset + r];
                if (tir == 0.0) {
                    continue;
                }
                for (j = 0; j < nx; ++j) {
                    const double g = 2.0 * tir * b->P[i * nx + j];
                    const double *tj = T + (long)j * l.ncol;
                    int k;
                    if (g == 0.0) {
                        continue;
                    }
                    for (k = 0; k < l.ncol; ++k) {
                        row[k] += g * tj[k];
                    }
                }
            }
        }
    }

    /* Input moves of the own motors: R (u_b - u_{b-1})^2, u_{-1} = u(k-1) / T_max. */
    for (i = 0; i < c->n_own; ++i) {
        const int mot = c->own_motor[i];
        for (blk = 0; blk < N; ++blk) {
            memset(v, 0, (size_t)l.ncol * sizeof(double));
            v[c->offset + blk * c->n_own + i] = 1.0;
            if (blk == 0) {
                v[l.pu + mot] = -1.0 / (double)c->T_max_Nm[mot];
            } else {
                v[c->offset + (blk - 1) * c->n_own + i] = -1.0;
            }
            accumulate(b, c, &l, v, s->r_du);
        }
    }
    /* Torque sharing: w (u_m,b - mean over the visible motors)^2. */
    if (s->w_share > 0.0) {
        for (blk = 0; blk < N; ++blk) {
            int mm;
            for (mm = 0; mm < n; ++mm) {
                if (!c->visible[mm]) {
                    continue;
                }
                memset(v, 0, (size_t)l.ncol * sizeof(double));
                for (j = 0; j < nu; ++j) {
                    if (c->u_block[j] == blk && c->visible[c->u_motor[j]]) {
                        v[j] = (c->u_motor[j] == mm ? 1.0 : 0.0) - 1.0 / (double)nvis;
                    }
                }
                accumulate(b, c, &l, v, s->w_share);
            }
        }
    }
    return TBM_OK;
}

/* ---- configuration hash -------------------------------------------------------------------- */

#define FNV_OFFSET 2166136261u
#define FNV_PRIME 16777619u

static uint32_t fnv_u32(uint32_t h, uint32_t v)
{
    int k;
    for (k = 0; k < 4; ++k) {
        h ^= (v >> (8 * k)) & 0xFFu;
        h *= FNV_PRIME;
    }
    return h;
}

static uint32_t fnv_int(uint32_t h, int v)
{
    return fnv_u32(h, (uint32_t)v);
}

/* Doubles by their IEEE-754 bits, low word first: the same on every platform. */
static uint32_t fnv_double(uint32_t h, double v)
{
    uint64_t bits;
    memcpy(&bits, &v, sizeof(bits));
    h = fnv_u32(h, (uint32_t)(bits & 0xFFFFFFFFu));
    return fnv_u32(h, (uint32_t)(bits >> 32));
}

tbm_err_t tbm_agent_config_hash(const tbm_params_t *p, const tbm_agent_settings_t *s, uint32_t *hash)
{
    uint32_t h = FNV_OFFSET;
    int i;
    if (p == NULL || s == NULL || hash == NULL) {
        return TBM_ERR_NULL;
    }
    if (p->n_motors < 1 || p->n_motors > TBM_MAX_MOTORS || s->n_blocks < 0 || s->n_blocks > TBM_MAX_BLOCKS) {
        return TBM_ERR_SIZE;
    }
    h = fnv_int(h, p->n_motors);
    h = fnv_double(h, p->J_m);
    h = fnv_double(h, p->b_m);
    h = fnv_double(h, p->r_m);
    for (i = 0; i < p->n_motors; ++i) {
        const tbm_motor_params_t *mp = &p->motor[i];
        h = fnv_double(h, mp->q);
        h = fnv_double(h, mp->J_d);
        h = fnv_double(h, mp->b_d);
        h = fnv_double(h, mp->J_c);
        h = fnv_double(h, mp->b_c);
        h = fnv_double(h, mp->r_i);
        h = fnv_double(h, mp->k_t);
        h = fnv_double(h, mp->c_t);
        h = fnv_double(h, mp->T_min_Nm);
        h = fnv_double(h, mp->T_max_Nm);
    }
    h = fnv_int(h, (int)s->mode);
    h = fnv_int(h, s->n_agents);
    for (i = 0; i < p->n_motors; ++i) {
        h = fnv_int(h, s->agent_of_motor[i]);
    }
    h = fnv_double(h, s->Ts_s);
    h = fnv_int(h, s->horizon);
    h = fnv_int(h, s->n_blocks);
    for (i = 0; i < s->n_blocks; ++i) {
        h = fnv_int(h, s->block_len[i]);
    }
    h = fnv_double(h, s->q_track);
    h = fnv_double(h, s->r_du);
    h = fnv_double(h, s->w_share);
    h = fnv_double(h, s->w_sync);
    h = fnv_int(h, s->terminal_cost);
    h = fnv_double(h, s->correction_gain);
    h = fnv_double(h, s->correction_motor_side);
    h = fnv_double(h, s->qp_accuracy);
    h = fnv_int(h, s->qp_iterations);
    h = fnv_int(h, s->qp_max_iterations);
    h = fnv_int(h, s->max_iterations);
    h = fnv_double(h, s->conv_tol_Nm);
    /* The drives only when they are not native, so that the hash of a native configuration is
     * what it was before the CiA 402 drives existed. */
    if (s->drives != (int)TBM_DRIVES_NATIVE) {
        h = fnv_int(h, s->drives);
        h = fnv_int(h, s->drive_node_id_base);
        h = fnv_int(h, s->drive_rated_torque_mNm);
    }
    if (s->seq_aggregate != 0) {
        /* the SEQ payload: folded in only when set, so that the hash of every other configuration stays */
        h = fnv_int(h, s->seq_aggregate);
    }
    /* the identifier plan: nodes on different plans would not hear each other */
    h = fnv_int(h, s->can_profile);
    h = fnv_int(h, s->can_node_id);
    h = fnv_int(h, s->can_supervisor_node_id);
    h = fnv_int(h, s->can_base_trip);
    h = fnv_int(h, s->can_base_sync);
    h = fnv_int(h, s->can_base_meas);
    h = fnv_int(h, s->can_base_config);
    h = fnv_int(h, s->can_base_reset);
    h = fnv_int(h, s->can_base_seq);
    h = fnv_int(h, s->can_base_setpoint);
    h = fnv_int(h, s->can_base_status);
    h = fnv_int(h, s->can_base_fault);
    *hash = h;
    return TBM_OK;
}


/* Hc U through the blocks: with equal motors in the model an own row (b, k) sees every other
 * motor's input of block c with the same weight, so Hc U = (Hc_a S) (x) 1 with S_c the sum of the
 * others' inputs in block c: N^2 + n_u multiply-adds instead of n_z (n_u - n_z). Detected here on
 * the stored (tbm_real_t) map, within 2 u of each weight plus 1e-11 of max |Hc| (the rounding of
 * the double sums that built the rows, as in tbm_qp.h); the map is then stored as used. */
static void detect_hc_kron(tbm_agent_cache_t *c)
{
    const int N = c->n_blocks, nu = c->n_u, nz = c->n_z, m = c->n_own;
    const double u = sizeof(tbm_real_t) == sizeof(double) ? DBL_EPSILON / 2.0 : (double)FLT_EPSILON / 2.0;
    double hmax = 0.0;
    int r, j, ok = 1;
    int seen[TBM_MAX_BLOCKS];
    c->hc_kron = 0;
    memset(c->Hc_a, 0, sizeof(c->Hc_a));
    if (nz == nu || m * N != nz) {
        return; /* no other agent */
    }
    memset(seen, 0, sizeof(seen));
    for (j = 0; j < nu; ++j) {
        if (j < c->offset || j >= c->offset + nz) {
            const int cb = c->u_block[j];
            for (r = 0; r < N; ++r) {
                if (!seen[cb]) {
                    c->Hc_a[r * N + cb] = c->Hc[(long)(r * m) * nu + j];
                }
            }
            seen[cb] = 1;
        }
    }
    for (r = 0; r < nz * nu; ++r) {
        hmax = fabs((double)c->Hc[r]) > hmax ? fabs((double)c->Hc[r]) : hmax;
    }
    for (r = 0; r < nz && ok; ++r) {
        for (j = 0; j < nu; ++j) {
            if (j < c->offset || j >= c->offset + nz) {
                const double a = (double)c->Hc_a[(r / m) * N + c->u_block[j]];
                if (!(fabs((double)c->Hc[(long)r * nu + j] - a) <= 2.0 * u * fabs(a) + 1e-11 * hmax)) {
                    ok = 0;
                    break;
                }
            }
        }
    }
    if (!ok || N * N + nu >= nz * (nu - nz)) {
        memset(c->Hc_a, 0, sizeof(c->Hc_a));
        return;
    }
    for (r = 0; r < nz; ++r) {
        for (j = 0; j < nu; ++j) {
            if (j < c->offset || j >= c->offset + nz) {
                c->Hc[(long)r * nu + j] = c->Hc_a[(r / m) * N + c->u_block[j]];
            }
        }
    }
    c->hc_kron = 1;
}

/* ---- initialisation ------------------------------------------------------------------------ */

/* The run-time limits at their start: T_now = T_max, the QP box the cache's. */
static void limits_reset(const tbm_agent_cache_t *c, tbm_agent_work_t *w)
{
    tbm_plaus_init(&w->plaus);
    memcpy(w->T_lim_Nm, c->T_max_Nm, sizeof(w->T_lim_Nm));
    memcpy(w->lb, c->qp.lb, sizeof(w->lb));
    memcpy(w->ub, c->qp.ub, sizeof(w->ub));
    w->share_all = (tbm_real_t)0;
    w->share_in = (tbm_real_t)0;
    memset(w->share_out, 0, sizeof(w->share_out));
}

tbm_err_t tbm_agent_init(tbm_agent_t *a, tbm_agent_cache_mem_t *cache, int id, const tbm_params_t *p,
                         const tbm_agent_settings_t *s, tbm_agent_build_t *scratch)
{
    tbm_agent_cache_t *c;
    tbm_agent_work_t *w;
    tbm_err_t err;
    int n, nx, N, i, j, blk, g, r;
    layout_t l;

    if (a == NULL || cache == NULL || p == NULL || s == NULL || scratch == NULL) {
        return TBM_ERR_NULL;
    }
    memset(a, 0, sizeof(*a)); /* TBM_AGENT_NONE until the build succeeds */
    err = tbm_params_check(p);
    if (err != TBM_OK) {
        return err;
    }
    err = tbm_agent_settings_check(s, p->n_motors);
    if (err != TBM_OK) {
        return err;
    }
    if (id < 0 || id >= s->n_agents) {
        return TBM_ERR_PARTITION;
    }
    memset(cache, 0, sizeof(*cache));
    c = (tbm_agent_cache_t *)(void *)cache->bytes;
    w = work_of(a);
    a->settings = *s;
    c->Ts_us = (uint32_t)(s->Ts_s * 1e6 + 0.5); /* Ts_s within the schema's range: no overflow */
    err = tbm_agent_config_hash(p, s, &c->config_hash);
    if (err != TBM_OK) {
        return err;
    }
    err = tbm_model_build(&scratch->model, p, s->Ts_s, &scratch->model_work);
    if (err != TBM_OK) {
        return err;
    }
    n = p->n_motors;
    nx = scratch->model.n_x;
    N = s->n_blocks;
    c->id = id;
    c->n_motors = n;
    c->n_agents = s->n_agents;
    c->n_blocks = N;
    c->n_x = nx;
    c->n_u = n * N;
    /* Global layout: agents in order; within an agent block-major, own motors ascending. */
    g = 0;
    for (j = 0; j < s->n_agents; ++j) {
        c->agent_offset[j] = g;
        for (i = 0; i < n; ++i) {
            if (s->agent_of_motor[i] == j && j == id) {
                c->own_motor[c->n_own++] = i;
            }
        }
        for (blk = 0; blk < N; ++blk) {
            for (i = 0; i < n; ++i) {
                if (s->agent_of_motor[i] == j) {
                    c->u_motor[g] = i;
                    c->u_block[g] = blk;
                    ++g;
                }
            }
        }
    }
    c->agent_offset[s->n_agents] = g;
    c->offset = c->agent_offset[id];
    c->n_z = c->n_own * N;
    l = make_layout(n, nx, c->n_u);
    c->n_p = l.np;
    for (blk = 0; blk < N; ++blk) {
        int start = 0;
        for (i = 0; i < blk; ++i) {
            start += s->block_len[i];
        }
        c->shift_src[blk] = block_of(s, start + 1 < s->horizon ? start + 1 : s->horizon - 1);
    }
    for (i = 0; i < n; ++i) {
        c->visible[i] = (unsigned char)(s->mode == TBM_MODE_DECENTRALIZED ? s->agent_of_motor[i] == id : 1);
        c->i_m[i] = (tbm_real_t)scratch->model.i_m[i];
        c->T_max_Nm[i] = (tbm_real_t)p->motor[i].T_max_Nm;
        c->T_min_Nm[i] = (tbm_real_t)p->motor[i].T_min_Nm;
        c->q[i] = (tbm_real_t)p->motor[i].q;
    }
    for (i = 0; i < nx * nx; ++i) {
        c->A[i] = (tbm_real_t)scratch->model.A[i];
    }
    for (i = 0; i < nx * n; ++i) {
        c->B[i] = (tbm_real_t)scratch->model.B[i];
    }
    for (i = 0; i < nx; ++i) {
        c->E[i] = (tbm_real_t)scratch->model.E[i];
    }
    for (i = 0; i < n; ++i) {
        c->gauge[TBM_X_THETA_P(n, i)] = (tbm_real_t)scratch->model.i_m[i];
    }
    c->gauge[TBM_X_THETA_M(n)] = (tbm_real_t)1;
    /* L_y of (31): outputs and errors ordered [omega_p,1..n, omega_m]. */
    for (i = 0; i < n; ++i) {
        c->Ly[i * (n + 1) + i] = (tbm_real_t)s->correction_gain;
        c->Ly[n * (n + 1) + i] =
            (tbm_real_t)(s->correction_gain * s->correction_motor_side / ((double)n * scratch->model.i_m[i]));
    }
    c->Ly[n * (n + 1) + n] = (tbm_real_t)(s->correction_gain * (1.0 - s->correction_motor_side));
    {
        double den = p->b_m;
        for (i = 0; i < n; ++i) {
            const tbm_motor_params_t *mp = &p->motor[i];
            const double im = scratch->model.i_m[i];
            const double bi = mp->b_d * mp->q * mp->q + mp->b_c;
            den += im * im * bi;
            c->ss_num[i] = (tbm_real_t)(im * mp->q);
            c->ss_twist_u[i] = (tbm_real_t)(mp->q / mp->k_t);
            c->ss_twist_w[i] = (tbm_real_t)(bi * im / mp->k_t);
        }
        c->ss_den = (tbm_real_t)den;
    }
    c->conv_tol_Nm = (tbm_real_t)s->conv_tol_Nm;
    c->w_share = (tbm_real_t)s->w_share;
    {
        tbm_plaus_settings_t ps;
        ps.Ts_s = s->Ts_s;
        ps.samples = s->plaus_samples;
        ps.omega_m_max_rad_s = s->plaus_omega_m_max_rad_s;
        ps.load_max_Nm = s->plaus_load_max_Nm;
        ps.rate_factor = s->plaus_rate_factor;
        ps.load_rise_s = s->plaus_load_rise_s;
        ps.cross_tol_rad_s = s->plaus_cross_tol_rad_s;
        err = tbm_plaus_config_from(&c->plaus, p, &ps);
        if (err != TBM_OK) {
            return err;
        }
    }

    err = build_cost(c, s, scratch);
    if (err != TBM_OK) {
        return err;
    }
    /* Split the own rows into the Hessian, the coupling map and the parameter map. */
    for (r = 0; r < c->n_z; ++r) {
        const double *row = scratch->rows + (long)r * l.ncol;
        for (j = 0; j < c->n_u; ++j) {
            const int own = j >= c->offset && j < c->offset + c->n_z;
            c->Hc[(long)r * c->n_u + j] = own ? (tbm_real_t)0 : (tbm_real_t)row[j];
        }
        for (j = 0; j < l.np; ++j) {
            c->F[(long)r * l.np + j] = (tbm_real_t)row[c->n_u + j];
        }
        scratch->lb[r] = (double)c->T_min_Nm[c->u_motor[c->offset + r]] /
                         (double)c->T_max_Nm[c->u_motor[c->offset + r]];
        scratch->ub[r] = 1.0;
    }
    detect_hc_kron(c);
    /* The own Hessian block, compacted in place at the front of rows (F and Hc are out): the
     * target r n_z + j never passes the source r ncol + offset + j, which is read first. */
    for (r = 0; r < c->n_z; ++r) {
        for (j = 0; j < c->n_z; ++j) {
            scratch->rows[(long)r * c->n_z + j] = scratch->rows[(long)r * l.ncol + c->offset + j];
        }
    }
    err = tbm_qp_setup(&c->qp, c->n_z, scratch->rows, scratch->lb, scratch->ub, s->qp_accuracy,
                       &scratch->qp_work);
    if (err != TBM_OK) {
        return err;
    }
    if (s->qp_iterations > 0) {
        c->qp_iterations = s->qp_iterations;
    } else {
        c->qp_iterations = c->qp.bound_iterations < s->qp_max_iterations ? c->qp.bound_iterations
                                                                         : s->qp_max_iterations;
    }
    c->settings = *s;
    c->condition = c->qp.lambda_max / c->qp.lambda_min;
    c->layout = tbm_agent_cache_layout();
    a->cache = c;
    limits_reset(c, w);
    w->state = TBM_AGENT_BUILT;
    return TBM_OK;
}

/* FNV-1a of the cache's layout: a cache written by one build is only valid for a build of the same
 * layout. Every field is listed; a new field must join the list (the sizeof term catches most). */
#define LAYOUT_FIELD(f) h = fnv_u32(fnv_u32(h, (uint32_t)offsetof(tbm_agent_cache_t, f)), \
                                    (uint32_t)sizeof(((tbm_agent_cache_t *)0)->f))
#define LAYOUT_QP(f) h = fnv_u32(fnv_u32(h, (uint32_t)offsetof(tbm_qp_cache_t, f)), \
                                 (uint32_t)sizeof(((tbm_qp_cache_t *)0)->f))

uint32_t tbm_agent_cache_layout(void)
{
    uint32_t h = FNV_OFFSET;
    h = fnv_u32(h, (uint32_t)sizeof(tbm_agent_cache_t));
    h = fnv_u32(h, (uint32_t)sizeof(tbm_real_t));
    h = fnv_u32(h, (uint32_t)sizeof(tbm_qp_cache_t));
    h = fnv_u32(h, (uint32_t)sizeof(tbm_agent_settings_t));
    LAYOUT_QP(n);
    LAYOUT_QP(H);
    LAYOUT_QP(lb);
    LAYOUT_QP(ub);
    LAYOUT_QP(step);
    LAYOUT_QP(beta);
    LAYOUT_QP(L);
    LAYOUT_QP(mu);
    LAYOUT_QP(accuracy);
    LAYOUT_QP(bound_iterations);
    LAYOUT_QP(kron_m);
    LAYOUT_QP(kron_a);
    LAYOUT_QP(kron_b);
    LAYOUT_FIELD(qp);
    LAYOUT_FIELD(settings);
    LAYOUT_FIELD(plaus);
    LAYOUT_FIELD(i_m);
    LAYOUT_FIELD(ss_num);
    LAYOUT_FIELD(ss_den);
    LAYOUT_FIELD(ss_twist_u);
    LAYOUT_FIELD(ss_twist_w);
    LAYOUT_FIELD(A);
    LAYOUT_FIELD(B);
    LAYOUT_FIELD(E);
    LAYOUT_FIELD(gauge);
    LAYOUT_FIELD(Ly);
    LAYOUT_FIELD(F);
    LAYOUT_FIELD(Hc);
    LAYOUT_FIELD(Hc_a);
    LAYOUT_FIELD(hc_kron);
    LAYOUT_FIELD(T_max_Nm);
    LAYOUT_FIELD(T_min_Nm);
    LAYOUT_FIELD(condition);
    LAYOUT_FIELD(conv_tol_Nm);
    LAYOUT_FIELD(w_share);
    LAYOUT_FIELD(config_hash);
    LAYOUT_FIELD(Ts_us);
    LAYOUT_FIELD(layout);
    LAYOUT_FIELD(id);
    LAYOUT_FIELD(n_motors);
    LAYOUT_FIELD(n_agents);
    LAYOUT_FIELD(n_blocks);
    LAYOUT_FIELD(n_x);
    LAYOUT_FIELD(n_own);
    LAYOUT_FIELD(n_z);
    LAYOUT_FIELD(n_u);
    LAYOUT_FIELD(n_p);
    LAYOUT_FIELD(offset);
    LAYOUT_FIELD(qp_iterations);
    LAYOUT_FIELD(own_motor);
    LAYOUT_FIELD(u_motor);
    LAYOUT_FIELD(u_block);
    LAYOUT_FIELD(agent_offset);
    LAYOUT_FIELD(shift_src);
    LAYOUT_FIELD(visible);
    return h;
}

tbm_err_t tbm_agent_attach_mem(tbm_agent_t *a, const tbm_agent_cache_mem_t *cache)
{
    return tbm_agent_attach(a, cache == NULL ? NULL : (const tbm_agent_cache_t *)(const void *)cache->bytes);
}

tbm_err_t tbm_agent_attach(tbm_agent_t *a, const tbm_agent_cache_t *cache)
{
    if (a == NULL || cache == NULL) {
        return TBM_ERR_NULL;
    }
    memset(a, 0, sizeof(*a));
    if (cache->layout != tbm_agent_cache_layout()) {
        return TBM_ERR_CONFIG;
    }
    /* tbm_agent_init checked the settings when it made the cache; what the layout cannot tell
     * (another struct, or memory that is no cache) fails these (integer checks only: no double
     * arithmetic on the MCU) */
    if (cache->n_motors < 1 || cache->n_motors > TBM_MAX_MOTORS || cache->n_agents < 1 ||
        cache->n_agents > TBM_MAX_AGENTS || cache->id < 0 || cache->id >= cache->n_agents ||
        cache->n_agents != cache->settings.n_agents || cache->n_blocks != cache->settings.n_blocks ||
        cache->n_z < 1 || cache->n_z > TBM_MAX_NZ || cache->qp.n != cache->n_z) {
        return TBM_ERR_CONFIG;
    }
    a->settings = cache->settings;
    a->cache = cache;
    limits_reset(cache, work_of(a));
    work_of(a)->state = TBM_AGENT_BUILT;
    return TBM_OK;
}

tbm_agent_state_t tbm_agent_state(const tbm_agent_t *a)
{
    if (a == NULL || !built(a)) {
        return TBM_AGENT_NONE;
    }
    return cwork_of(a)->state;
}

/* ---- online loop --------------------------------------------------------------------------- */

tbm_err_t tbm_meas_check(const tbm_meas_t *m, int n_motors)
{
    int i;
    if (m == NULL) {
        return TBM_ERR_NULL;
    }
    if (n_motors < 1 || n_motors > TBM_MAX_MOTORS) {
        return TBM_ERR_SIZE;
    }
    if (!isfinite(m->omega_m_rad_s) || !isfinite(m->load_Nm) || !isfinite(m->omega_ref_rad_s)) {
        return TBM_ERR_NUMERIC;
    }
    for (i = 0; i < n_motors; ++i) {
        if (!isfinite(m->omega_p_rad_s[i])) {
            return TBM_ERR_NUMERIC;
        }
    }
    return TBM_OK;
}

static int meas_finite(const tbm_meas_t *m, int n)
{
    return tbm_meas_check(m, n) == TBM_OK;
}

/* The measured signals of m in the order of tbm_plaus.h: omega_p,1..n, omega_m, T_L. */
static void meas_signals(const tbm_meas_t *m, int n, tbm_real_t *x)
{
    memcpy(x, m->omega_p_rad_s, (size_t)n * sizeof(tbm_real_t));
    x[TBM_PLAUS_OMEGA_M(n)] = m->omega_m_rad_s;
    x[TBM_PLAUS_LOAD(n)] = m->load_Nm;
}

/* The lower limit in force: T_min, or T_now where a run-time limit lies below T_min. */
static tbm_real_t low_limit(const tbm_agent_cache_t *c, const tbm_agent_work_t *w, int motor)
{
    return c->T_min_Nm[motor] < w->T_lim_Nm[motor] ? c->T_min_Nm[motor] : w->T_lim_Nm[motor];
}

/* Into [low_limit, T_now]. Written so that a NaN (every comparison false) maps to the lower limit,
 * the least torque, instead of passing through. */
static tbm_real_t clamp_torque(const tbm_agent_cache_t *c, const tbm_agent_work_t *w, int motor, tbm_real_t t)
{
    const tbm_real_t lo = low_limit(c, w, motor);
    const tbm_real_t hi = w->T_lim_Nm[motor];
    return t > lo ? (t < hi ? t : hi) : lo;
}

tbm_err_t tbm_agent_reset(tbm_agent_t *a, const tbm_meas_t *m)
{
    const tbm_agent_cache_t *c;
    tbm_agent_work_t *w;
    tbm_real_t u, u_lo, u_hi;
    int i, n, r;

    if (a == NULL || m == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    w = work_of(a);
    n = c->n_motors;
    if (!meas_finite(m, n)) {
        return TBM_ERR_NUMERIC;
    }
    u_lo = c->T_min_Nm[0];
    u_hi = c->T_max_Nm[0];
    for (i = 1; i < n; ++i) {
        u_lo = c->T_min_Nm[i] > u_lo ? c->T_min_Nm[i] : u_lo;
        u_hi = c->T_max_Nm[i] < u_hi ? c->T_max_Nm[i] : u_hi;
    }
    /* The equal torque on all motors that holds the measured speed against the measured load
     * (what the drive is applying at a steady start), and this agent's model at rest with it:
     * a DECENTRALIZED agent's model sees only its own motors and so rests at a lower speed. In
     * tbm_real_t: the reset runs on the MCU, and its rounding is far below the QP's. */
    {
        tbm_real_t x[TBM_PLAUS_MAX_SIGNALS];
        meas_signals(m, n, x);
        (void)tbm_plaus_start(&w->plaus, &c->plaus, x); /* cannot fail: the cache's config, x given */
    }
    u = (c->ss_den * m->omega_m_rad_s + m->load_Nm) / torque_gain(c, 1);
    u = u > u_lo ? (u < u_hi ? u : u_hi) : u_lo; /* a NaN (0/0, inf - inf) maps to u_lo */
    equilibrium(c, u, m->load_Nm, w->x_pred);
    for (i = 0; i < n; ++i) {
        w->u_prev_Nm[i] = clamp_torque(c, w, i, u); /* a failed drive (T_now = 0) rests at 0 */
    }
    w->load_Nm = m->load_Nm; /* tbm_agent_skip right after a reset integrates with it */
    for (r = 0; r < c->n_z; ++r) {
        const int mot = c->u_motor[c->offset + r];
        a->sol.z[r] = w->u_prev_Nm[mot] / c->T_max_Nm[mot];
    }
    w->state = TBM_AGENT_READY;
    return TBM_OK;
}

/* Block b takes old block shift_src[b] >= b, so the shift runs in place. */
static void shift_blocks(const tbm_agent_cache_t *c, tbm_real_t *z, int n_own)
{
    int blk, i;
    for (blk = 0; blk < c->n_blocks; ++blk) {
        const int src = c->shift_src[blk];
        for (i = 0; i < n_own; ++i) {
            z[blk * n_own + i] = z[src * n_own + i];
        }
    }
}

tbm_err_t tbm_agent_begin(tbm_agent_t *a, const tbm_meas_t *m_in)
{
    const tbm_agent_cache_t *c;
    tbm_agent_work_t *w;
    tbm_real_t *e;
    tbm_real_t th;
    tbm_real_t sig[TBM_PLAUS_MAX_SIGNALS];
    tbm_meas_t mf;
    const tbm_meas_t *m = &mf;
    int n, nx, ny, i, j;
    tbm_err_t err;

    if (a == NULL || m_in == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a) || cwork_of(a)->state == TBM_AGENT_IN_SAMPLE) {
        return TBM_ERR_STATE; /* a sample must end (commit or skip) before the next begins */
    }
    c = a->cache;
    w = work_of(a);
    n = c->n_motors;
    nx = c->n_x;
    ny = n + 1;
    if (!meas_finite(m_in, n)) {
        return TBM_ERR_NUMERIC;
    }
    if (w->state == TBM_AGENT_BUILT) {
        err = tbm_agent_reset(a, m_in);
        if (err != TBM_OK) {
            return err;
        }
    }
    /* Plausibility: from here on only m, the measurements with every implausible signal
     * replaced by its last good value, reaches the prediction. */
    mf = *m_in;
    meas_signals(m_in, n, sig);
    (void)tbm_plaus_filter(&w->plaus, &c->plaus, sig, sig); /* cannot fail: the cache's config */
    memcpy(mf.omega_p_rad_s, sig, (size_t)n * sizeof(tbm_real_t));
    mf.omega_m_rad_s = sig[TBM_PLAUS_OMEGA_M(n)];
    mf.load_Nm = sig[TBM_PLAUS_LOAD(n)];
    /* Re-reference the common rotation (A v = v, C v = 0) so that theta_m = 0 and the twists
     * keep full precision however long the machine runs. */
    th = w->x_pred[TBM_X_THETA_M(n)];
    for (i = 0; i < nx; ++i) {
        w->x_pred[i] -= th * c->gauge[i];
    }
    /* Output error y_k - y_{k|k-1} and its correction L_y e of (31). */
    e = a->sol.y_err;
    for (i = 0; i < n; ++i) {
        e[i] = m->omega_p_rad_s[i] - w->x_pred[TBM_X_OMEGA_P(n, i)];
    }
    e[n] = m->omega_m_rad_s - w->x_pred[TBM_X_OMEGA_M(n)];
    /* p = [x, u(k-1), T_L, d_p, d_m] */
    for (i = 0; i < nx; ++i) {
        w->p[i] = w->x_pred[i];
    }
    for (i = 0; i < n; ++i) {
        w->p[nx + i] = w->u_prev_Nm[i];
    }
    w->p[nx + n] = m->load_Nm;
    for (i = 0; i < ny; ++i) {
        tbm_real_t d = (tbm_real_t)0;
        const tbm_real_t *ly = c->Ly + i * ny;
        for (j = 0; j < ny; ++j) {
            d += ly[j] * e[j];
        }
        w->p[nx + n + 1 + i] = d;
    }
    w->p[nx + n + 1 + n] -= m->omega_ref_rad_s;
    w->load_Nm = m->load_Nm;
    tbm_la_gemv(c->F, c->n_p, c->n_z, c->n_p, w->p, zero_nz, w->f0);
    shift_blocks(c, a->sol.z, c->n_own);
    w->state = TBM_AGENT_IN_SAMPLE;
    return TBM_OK;
}

/*
 * The sharing term without the motors left out of it (share_out, tbm_agent_set_limits). The
 * cache's H counts every visible motor in the mean: the gradient of own variable r of block b
 * holds 2 w (u_r - S_vis,b / n_vis). The sharing among the motors still counted asks for
 * 2 w (u_r - S_in,b / n_in). Their difference, 2 w (S_vis,b / n_vis - S_in,b / n_in), is added to
 * f with the sums at the current sequences (own: the warm start or the last iterate; others: their
 * latest). H, the box and so the QP's certificate stay the cache's; at a fixed point (the
 * iterations converged, or a steady state) the solution is the one of the cost without the motors
 * left out. Lagging the own part is a contraction: the Hessian it leaves out,
 * 2 w (1/n_in - 1/n_vis) 1 1' per block, is positive semi-definite and the cost without the motors
 * left out stays positive definite (the r_du term).
 */
static void share_correct(const tbm_agent_cache_t *c, tbm_agent_work_t *w, const tbm_real_t *U, const tbm_real_t *z)
{
    tbm_real_t s_vis[TBM_MAX_BLOCKS];
    tbm_real_t s_in[TBM_MAX_BLOCKS];
    const int lo = c->offset;
    const int hi = c->offset + c->n_z;
    int j;
    memset(s_vis, 0, sizeof(s_vis));
    memset(s_in, 0, sizeof(s_in));
    for (j = 0; j < c->n_u; ++j) {
        const int mot = c->u_motor[j];
        const int own = j >= lo && j < hi;
        /* DECENTRALIZED (U = NULL) sees only its own motors */
        if (c->visible[mot] && (own || U != NULL)) {
            const tbm_real_t v = own ? z[j - lo] : U[j];
            s_vis[c->u_block[j]] += v;
            if (!w->share_out[mot]) {
                s_in[c->u_block[j]] += v;
            }
        }
    }
    for (j = 0; j < c->n_z; ++j) {
        if (!w->share_out[c->u_motor[lo + j]]) {
            const int b = c->u_block[lo + j];
            w->f[j] += w->share_all * s_vis[b] - w->share_in * s_in[b];
        }
    }
}

tbm_err_t tbm_agent_iterate(tbm_agent_t *a, const tbm_real_t *U, tbm_real_t *U_out)
{
    const tbm_agent_cache_t *c;
    tbm_agent_work_t *w;
    tbm_real_t dmax = (tbm_real_t)0;
    int r, nz, nu, lo, hi;
    tbm_err_t err;

    if (a == NULL || U_out == NULL || (U == NULL && a->settings.mode != TBM_MODE_DECENTRALIZED)) {
        return TBM_ERR_NULL;
    }
    if (!built(a) || cwork_of(a)->state != TBM_AGENT_IN_SAMPLE) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    w = work_of(a);
    nz = c->n_z;
    nu = c->n_u;
    lo = c->offset;
    hi = c->offset + nz;
    /* f = f0 + Hc U: the other agents' latest sequences as known inputs (the columns before and
     * after the own block). */
    if (a->settings.mode != TBM_MODE_DECENTRALIZED && c->hc_kron) {
        /* Hc U = (Hc_a S) (x) 1, S the other agents' inputs summed per block */
        tbm_real_t S[TBM_MAX_BLOCKS];
        tbm_real_t t[TBM_MAX_BLOCKS];
        const int N = c->n_blocks;
        const int m = c->n_own;
        int b, k;
        memset(S, 0, sizeof(S));
        for (r = 0; r < lo; ++r) {
            S[c->u_block[r]] += U[r];
        }
        for (r = hi; r < nu; ++r) {
            S[c->u_block[r]] += U[r];
        }
        tbm_la_gemv(c->Hc_a, N, N, N, S, zero_nz, t);
        r = 0;
        for (b = 0; b < N; ++b) {
            for (k = 0; k < m; ++k) {
                w->f[r] = w->f0[r] + t[b];
                ++r;
            }
        }
    } else if (a->settings.mode != TBM_MODE_DECENTRALIZED) {
        tbm_la_gemv(c->Hc, nu, nz, lo, U, w->f0, w->f);
        tbm_la_gemv(c->Hc + hi, nu, nz, nu - hi, U + hi, w->f, w->f);
    } else {
        memcpy(w->f, w->f0, (size_t)nz * sizeof(tbm_real_t));
    }
    if (w->share_in != (tbm_real_t)0) {
        share_correct(c, w, U, a->sol.z); /* a motor left out of the sharing (set_limits) */
    }
    /* qp_online: stop at the count the warm start certifies (at most c->qp_iterations); else
     * exactly c->qp_iterations. */
    err = tbm_qp_solve_box(&c->qp, w->lb, w->ub, w->f, a->sol.z, c->qp_iterations,
                           a->settings.qp_iterations == 0 && a->settings.qp_online, &w->qp, &w->qp_sol);
    if (err != TBM_OK) {
        return err;
    }
    for (r = 0; r < nz; ++r) {
        tbm_real_t d = (w->qp_sol.z[r] - a->sol.z[r]) * c->T_max_Nm[c->u_motor[lo + r]];
        if (d < (tbm_real_t)0) {
            d = -d;
        }
        if (d > dmax) {
            dmax = d;
        }
        a->sol.z[r] = w->qp_sol.z[r];
        U_out[r] = w->qp_sol.z[r];
    }
    a->sol.delta_Nm = dmax;
    a->sol.qp_residual = w->qp_sol.residual;
    a->sol.qp_status = w->qp_sol.status;
    a->sol.qp_iterations = w->qp_sol.iterations;
    return TBM_OK;
}

/* x(k+1|k) = A x(k|k-1) + B u(k) + E T_L(k): the independent model of (31). */
static tbm_err_t advance_model(tbm_agent_t *a, const tbm_real_t *torques_Nm)
{
    const tbm_agent_cache_t *c = a->cache;
    tbm_agent_work_t *w = work_of(a);
    tbm_real_t xn[TBM_MAX_NX];
    const int n = c->n_motors;
    const int nx = c->n_x;
    int i, j;

    for (i = 0; i < n; ++i) {
        if (!isfinite(torques_Nm[i])) {
            return TBM_ERR_NUMERIC;
        }
    }
    for (i = 0; i < nx; ++i) {
        const tbm_real_t *ai = c->A + i * nx;
        const tbm_real_t *bi = c->B + i * n;
        tbm_real_t s = c->E[i] * w->load_Nm;
        for (j = 0; j < nx; ++j) {
            s += ai[j] * w->x_pred[j];
        }
        for (j = 0; j < n; ++j) {
            if (c->visible[j]) {
                s += bi[j] * torques_Nm[j];
            }
        }
        xn[i] = s;
    }
    memcpy(w->x_pred, xn, (size_t)nx * sizeof(tbm_real_t));
    memcpy(w->u_prev_Nm, torques_Nm, (size_t)n * sizeof(tbm_real_t));
    w->state = TBM_AGENT_READY;
    return TBM_OK;
}

tbm_err_t tbm_agent_commit(tbm_agent_t *a, const tbm_real_t *torques_Nm)
{
    const tbm_agent_cache_t *c;
    int i;
    if (a == NULL || torques_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a) || cwork_of(a)->state != TBM_AGENT_IN_SAMPLE) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    /* Reject (not clamp) a torque outside the limits: see tbm_agent.h. Non-finite first, so a
     * NaN is reported as such. */
    for (i = 0; i < c->n_motors; ++i) {
        const tbm_real_t t = torques_Nm[i];
        if (!isfinite(t)) {
            return TBM_ERR_NUMERIC;
        }
        if (t < low_limit(c, cwork_of(a), i) || t > c->T_max_Nm[i]) {
            return TBM_ERR_LIMITS;
        }
    }
    return advance_model(a, torques_Nm);
}

tbm_err_t tbm_agent_skip(tbm_agent_t *a, const tbm_real_t *torques_Nm)
{
    const tbm_agent_cache_t *c;
    tbm_real_t t[TBM_MAX_MOTORS];
    int i;
    if (a == NULL || torques_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a) || cwork_of(a)->state == TBM_AGENT_BUILT) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    /* Into [low_limit, T_max]; advance_model rejects a non-finite torque before using any. */
    for (i = 0; i < c->n_motors; ++i) {
        const tbm_real_t lo = low_limit(c, cwork_of(a), i);
        t[i] = torques_Nm[i] < lo ? lo : (torques_Nm[i] > c->T_max_Nm[i] ? c->T_max_Nm[i] : torques_Nm[i]);
    }
    return advance_model(a, t);
}

/* Which visible motors leave the sharing mean (TBM_AGENT_SHARE_MIN_FRACTION, tbm_agent.h) and
 * the weights of share_correct; none left out, or none left in: no correction. */
static void share_limits(const tbm_agent_cache_t *c, tbm_agent_work_t *w)
{
    int i;
    int n_vis = 0;
    int n_in = 0;
    for (i = 0; i < c->n_motors; ++i) {
        const tbm_real_t now = w->T_lim_Nm[i];
        const int out = c->visible[i] != 0u &&
                        (now <= c->T_min_Nm[i] || now < (tbm_real_t)TBM_AGENT_SHARE_MIN_FRACTION * c->T_max_Nm[i]);
        w->share_out[i] = (unsigned char)out;
        n_vis += c->visible[i] != 0u ? 1 : 0;
        n_in += (c->visible[i] != 0u && !out) ? 1 : 0;
    }
    w->share_all = (tbm_real_t)0;
    w->share_in = (tbm_real_t)0;
    /* c->w_share, not the settings' double: no double arithmetic online (a single-precision MCU) */
    if (c->w_share > (tbm_real_t)0 && n_in > 0 && n_in < n_vis) {
        const tbm_real_t w2 = (tbm_real_t)2 * c->w_share;
        w->share_all = w2 / (tbm_real_t)n_vis;
        w->share_in = w2 / (tbm_real_t)n_in;
    }
}

tbm_err_t tbm_agent_set_limits(tbm_agent_t *a, const tbm_real_t *T_max_now_Nm)
{
    const tbm_agent_cache_t *c;
    tbm_agent_work_t *w;
    int i, r;
    if (a == NULL || T_max_now_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    w = work_of(a);
    for (i = 0; i < c->n_motors; ++i) {
        if (!isfinite(T_max_now_Nm[i])) {
            return TBM_ERR_NUMERIC;
        }
        if (!(T_max_now_Nm[i] >= (tbm_real_t)0 && T_max_now_Nm[i] <= c->T_max_Nm[i])) {
            return TBM_ERR_LIMITS;
        }
    }
    memcpy(w->T_lim_Nm, T_max_now_Nm, (size_t)c->n_motors * sizeof(tbm_real_t));
    /* Own variable r: [min(T_min, T_now), T_now] / T_max, never wider than the cache's box (its
     * width T_now - T_min <= T_max - T_min, or 0), as tbm_qp_solve_box requires. */
    for (r = 0; r < c->n_z; ++r) {
        const int mot = c->u_motor[c->offset + r];
        const tbm_real_t now = T_max_now_Nm[mot];
        if (now == c->T_max_Nm[mot]) {
            w->ub[r] = c->qp.ub[r];
            w->lb[r] = c->qp.lb[r];
        } else {
            w->ub[r] = now / c->T_max_Nm[mot];
            w->lb[r] = now < c->T_min_Nm[mot] ? w->ub[r] : c->qp.lb[r];
            if (w->ub[r] < w->lb[r]) {
                w->ub[r] = w->lb[r]; /* T_now just above T_min: the quotient may round below lb */
            }
        }
    }
    share_limits(c, w);
    return TBM_OK;
}

tbm_err_t tbm_agent_plaus(const tbm_agent_t *a, tbm_plaus_t *st)
{
    if (a == NULL || st == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    *st = cwork_of(a)->plaus;
    return TBM_OK;
}

tbm_err_t tbm_agent_plaus_fault(const tbm_agent_t *a, uint32_t *events, int *signal)
{
    if (a == NULL || events == NULL || signal == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    *events = cwork_of(a)->plaus.fault_events;
    *signal = cwork_of(a)->plaus.fault ? cwork_of(a)->plaus.fault_signal : -1;
    return TBM_OK;
}

tbm_err_t tbm_agent_limits(const tbm_agent_t *a, tbm_real_t *T_max_now_Nm)
{
    if (a == NULL || T_max_now_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    memcpy(T_max_now_Nm, cwork_of(a)->T_lim_Nm, (size_t)a->cache->n_motors * sizeof(tbm_real_t));
    return TBM_OK;
}

static int ready(const tbm_agent_t *a)
{
    return built(a) && cwork_of(a)->state != TBM_AGENT_BUILT;
}

tbm_err_t tbm_agent_first_torques(const tbm_agent_t *a, tbm_real_t *torques_Nm)
{
    const tbm_agent_cache_t *c;
    int i;
    if (a == NULL || torques_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (!ready(a)) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    for (i = 0; i < c->n_own; ++i) {
        const int m = c->own_motor[i];
        /* z = T_min / T_max times T_max may round just below T_min */
        torques_Nm[i] = clamp_torque(c, cwork_of(a), m, a->sol.z[i] * c->T_max_Nm[m]);
    }
    return TBM_OK;
}

tbm_err_t tbm_agent_applied_torques(const tbm_agent_t *a, const tbm_real_t *U, tbm_real_t *torques_Nm)
{
    const tbm_agent_cache_t *c;
    tbm_real_t own[TBM_MAX_MOTORS];
    int j, i;
    tbm_err_t err;
    if (a == NULL || U == NULL || torques_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    err = tbm_agent_first_torques(a, own);
    if (err != TBM_OK) {
        return err;
    }
    c = a->cache;
    /* The first block of agent j's slice holds its motors' first torques (block-major). */
    for (j = 0; j < c->n_agents; ++j) {
        const int off = c->agent_offset[j];
        const int own_j = (c->agent_offset[j + 1] - off) / c->n_blocks;
        for (i = 0; i < own_j; ++i) {
            const int mot = c->u_motor[off + i];
            torques_Nm[mot] = clamp_torque(c, cwork_of(a), mot, U[off + i] * c->T_max_Nm[mot]);
        }
    }
    for (i = 0; i < c->n_own; ++i) {
        torques_Nm[c->own_motor[i]] = own[i];
    }
    return TBM_OK;
}

tbm_err_t tbm_agent_last_torques(const tbm_agent_t *a, tbm_real_t *torques_Nm)
{
    if (a == NULL || torques_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (!ready(a)) {
        return TBM_ERR_STATE;
    }
    memcpy(torques_Nm, cwork_of(a)->u_prev_Nm, (size_t)a->cache->n_motors * sizeof(tbm_real_t));
    return TBM_OK;
}

tbm_err_t tbm_agent_shift(const tbm_agent_t *a, tbm_real_t *z, int n_own)
{
    if (a == NULL || z == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    if (n_own < 1 || n_own > a->cache->n_motors) {
        return TBM_ERR_SIZE;
    }
    shift_blocks(a->cache, z, n_own);
    return TBM_OK;
}

int tbm_agent_coupling_by_blocks(const tbm_agent_t *a)
{
    return a != NULL && built(a) && a->cache->hc_kron != 0;
}

tbm_err_t tbm_agent_rest_sequences(const tbm_agent_t *a, tbm_real_t *U)
{
    const tbm_agent_cache_t *c;
    const tbm_agent_work_t *w;
    int j;
    if (a == NULL || U == NULL) {
        return TBM_ERR_NULL;
    }
    if (!ready(a)) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    w = cwork_of(a);
    for (j = 0; j < c->n_u; ++j) {
        const int mot = c->u_motor[j];
        U[j] = w->u_prev_Nm[mot] / c->T_max_Nm[mot];
    }
    return TBM_OK;
}

tbm_err_t tbm_agent_info(const tbm_agent_t *a, tbm_agent_info_t *info)
{
    const tbm_agent_cache_t *c;
    if (a == NULL || info == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    memset(info, 0, sizeof(*info));
    info->id = c->id;
    info->n_motors = c->n_motors;
    info->n_agents = c->n_agents;
    info->n_blocks = c->n_blocks;
    info->n_own = c->n_own;
    info->n_z = c->n_z;
    info->n_u = c->n_u;
    info->offset = c->offset;
    info->n_x = c->n_x;
    info->n_p = c->n_p;
    memcpy(info->T_min_Nm, c->T_min_Nm, (size_t)c->n_motors * sizeof(tbm_real_t));
    memcpy(info->T_max_Nm, c->T_max_Nm, (size_t)c->n_motors * sizeof(tbm_real_t));
    memcpy(info->q, c->q, (size_t)c->n_motors * sizeof(tbm_real_t));
    info->conv_tol_Nm = c->conv_tol_Nm;
    memcpy(info->own_motor, c->own_motor, (size_t)c->n_own * sizeof(int));
    memcpy(info->agent_offset, c->agent_offset, (size_t)(c->n_agents + 1) * sizeof(int));
    info->config_hash = c->config_hash;
    info->Ts_us = c->Ts_us;
    info->L = c->qp.L;
    info->mu = c->qp.mu;
    info->condition = c->condition;
    info->bound_iterations = c->qp.bound_iterations;
    info->qp_iterations = c->qp_iterations;
    info->certified = c->qp_iterations >= c->qp.bound_iterations;
    return TBM_OK;
}

tbm_err_t tbm_agent_last_qp(const tbm_agent_t *a, tbm_real_t *H, tbm_real_t *f, tbm_real_t *lb, tbm_real_t *ub)
{
    const tbm_agent_cache_t *c;
    size_t nz;
    if (a == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    nz = (size_t)c->n_z;
    if (H != NULL) {
        memcpy(H, c->qp.H, nz * nz * sizeof(tbm_real_t));
    }
    if (f != NULL) {
        memcpy(f, cwork_of(a)->f, nz * sizeof(tbm_real_t));
    }
    if (lb != NULL) {
        memcpy(lb, cwork_of(a)->lb, nz * sizeof(tbm_real_t));
    }
    if (ub != NULL) {
        memcpy(ub, cwork_of(a)->ub, nz * sizeof(tbm_real_t));
    }
    return TBM_OK;
}

tbm_err_t tbm_agent_gradient_maps(const tbm_agent_t *a, tbm_real_t *Hc, tbm_real_t *F, tbm_real_t *Ly)
{
    const tbm_agent_cache_t *c;
    if (a == NULL) {
        return TBM_ERR_NULL;
    }
    if (!built(a)) {
        return TBM_ERR_STATE;
    }
    c = a->cache;
    if (Hc != NULL) {
        memcpy(Hc, c->Hc, (size_t)c->n_z * (size_t)c->n_u * sizeof(tbm_real_t));
    }
    if (F != NULL) {
        memcpy(F, c->F, (size_t)c->n_z * (size_t)c->n_p * sizeof(tbm_real_t));
    }
    if (Ly != NULL) {
        memcpy(Ly, c->Ly, (size_t)(c->n_motors + 1) * (size_t)(c->n_motors + 1) * sizeof(tbm_real_t));
    }
    return TBM_OK;
}

tbm_err_t tbm_agent_model_state(const tbm_agent_t *a, tbm_real_t *x)
{
    if (a == NULL || x == NULL) {
        return TBM_ERR_NULL;
    }
    if (!ready(a)) {
        return TBM_ERR_STATE;
    }
    memcpy(x, cwork_of(a)->x_pred, (size_t)a->cache->n_x * sizeof(tbm_real_t));
    return TBM_OK;
}
