/* MPC agent of the sequential-and-iterative distributed controller. */
#include <math.h>
#include <string.h>
#include "tbm/tbm_agent.h"
#include "tbm_linalg.h"

#define PHASE_NONE 0
#define PHASE_INIT 1
#define PHASE_READY 2
#define PHASE_SAMPLE 3

/* Riccati recursion of the terminal cost: stop when the largest change of P is below this share
 * of its largest entry; the slow speed mode (tau ~ 9 s at Ts = 10 ms) needs a few thousand steps. */
#define RICCATI_TOL 1e-11
#define RICCATI_MAX_STEPS 200000

static const char *const mode_msg[TBM_MODE_COUNT_] = {
    "sequential", "parallel", "decentralized", "centralized",
};

const char *tbm_mode_str(tbm_mode_t mode)
{
    if ((unsigned)mode >= (unsigned)TBM_MODE_COUNT_) {
        return "unknown";
    }
    return mode_msg[mode];
}

static const int default_blocks[] = {1, 2, 4, 8, 16, 32, 48, 64, 64, 61};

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
    s->Ts_s = 0.01;
    s->horizon = 300;
    s->n_blocks = (int)(sizeof(default_blocks) / sizeof(default_blocks[0]));
    for (i = 0; i < s->n_blocks; ++i) {
        s->block_len[i] = default_blocks[i];
    }
    s->q_track = 1.0;
    s->r_du = 10.0;
    s->w_share = 1.0;
    s->w_sync = 0.0;
    s->terminal_cost = 0;
    s->correction_gain = 1.0;
    s->correction_motor_side = 1.0;
    s->qp_accuracy = 1e-4;
    s->qp_iterations = 0;
    s->qp_max_iterations = 1000;
    s->qp_online = 0;
    s->max_iterations = 3;
    s->conv_tol_Nm = 0.1;
    return TBM_OK;
}

static int weight_ok(double w)
{
    return isfinite(w) && w >= 0.0;
}

tbm_err_t tbm_agent_settings_check(const tbm_agent_settings_t *s, int n_motors)
{
    int i, start;
    int count[TBM_MAX_AGENTS];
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
    if (!(s->Ts_s >= 0.001 && s->Ts_s <= 0.1)) {
        return TBM_ERR_SAMPLE_TIME;
    }
    if (s->horizon < 1 || s->horizon > TBM_MAX_HORIZON || s->n_blocks < 1 || s->n_blocks > TBM_MAX_BLOCKS) {
        return TBM_ERR_HORIZON;
    }
    start = 0;
    for (i = 0; i < s->n_blocks; ++i) {
        if (s->block_len[i] < 1) {
            return TBM_ERR_HORIZON;
        }
        start += s->block_len[i];
        if (start > s->horizon) {
            return TBM_ERR_HORIZON;
        }
    }
    for (i = 0; i < s->n_agents; ++i) {
        if (count[i] * s->n_blocks > TBM_MAX_NZ) {
            return TBM_ERR_SIZE;
        }
    }
    if (!weight_ok(s->q_track) || !weight_ok(s->r_du) || !weight_ok(s->w_share) || !weight_ok(s->w_sync)) {
        return TBM_ERR_WEIGHT;
    }
    if (s->terminal_cost != 0 && s->terminal_cost != 1) {
        return TBM_ERR_SETTING;
    }
    if (!(s->correction_gain >= 0.0 && s->correction_gain <= 1.0) ||
        !(s->correction_motor_side >= 0.0 && s->correction_motor_side <= 1.0)) {
        return TBM_ERR_SETTING;
    }
    if (!(s->qp_accuracy > 0.0 && s->qp_accuracy < 1.0) || s->qp_iterations < 0 ||
        (s->qp_iterations == 0 && s->qp_max_iterations < 1) || (s->qp_online != 0 && s->qp_online != 1)) {
        return TBM_ERR_SETTING;
    }
    if (s->max_iterations < 1 || !(isfinite(s->conv_tol_Nm) && s->conv_tol_Nm >= 0.0)) {
        return TBM_ERR_SETTING;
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
static void equilibrium(const tbm_agent_cache_t *c, double u, double load, double *x)
{
    const int n = c->n_motors;
    double num = 0.0;
    double w;
    int i;
    for (i = 0; i < n; ++i) {
        num += c->visible[i] ? c->ss_num[i] : 0.0;
    }
    w = (u * num - load) / c->ss_den;
    for (i = 0; i < n; ++i) {
        const double ui = c->visible[i] ? u : 0.0;
        x[TBM_X_THETA_P(n, i)] = c->ss_twist_u[i] * ui - c->ss_twist_w[i] * w;
        x[TBM_X_OMEGA_P(n, i)] = c->i_m[i] * w;
    }
    x[TBM_X_THETA_M(n)] = 0.0;
    x[TBM_X_OMEGA_M(n)] = w;
}

/* Sum of i_m q over the visible motors (all = 0) or over all motors (all = 1). */
static double torque_gain(const tbm_agent_cache_t *c, int all)
{
    double num = 0.0;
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
                v -= c->i_m[i] * m->A[TBM_X_THETA_M(n) * nx + xj];
            }
            Ar[i * nr + j] = v;
        }
        for (j = 0; j < n; ++j) {
            double v = 0.0;
            if (c->visible[j]) {
                v = m->B[xi * n + j];
                if (i < n) {
                    v -= c->i_m[i] * m->B[TBM_X_THETA_M(n) * n + j];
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
            const double ti = i < n ? -c->i_m[i] : 0.0;
            const double tj = j < n ? -c->i_m[j] : 0.0;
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

static tbm_err_t build_cost(tbm_agent_t *a, tbm_agent_build_t *b)
{
    const tbm_agent_settings_t *s = &a->settings;
    tbm_agent_cache_t *c = &a->cache;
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
        equilibrium(c, c->ss_den / torque_gain(c, 0), 0.0, xs_w);
        equilibrium(c, 1.0 / torque_gain(c, 0), 1.0, xs_l);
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
                    coef = ((i == mm ? 1.0 : 0.0) - 1.0 / (double)nvis) / c->i_m[i];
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

tbm_err_t tbm_agent_init(tbm_agent_t *a, int id, const tbm_params_t *p, const tbm_agent_settings_t *s,
                         tbm_agent_build_t *scratch)
{
    tbm_agent_cache_t *c;
    tbm_err_t err;
    int n, nx, N, i, j, blk, g, r;
    layout_t l;

    if (a == NULL || p == NULL || s == NULL || scratch == NULL) {
        return TBM_ERR_NULL;
    }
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
    memset(a, 0, sizeof(*a));
    a->settings = *s;
    c = &a->cache;
    err = tbm_model_build(&scratch->model, p, s->Ts_s, &scratch->model_work);
    if (err != TBM_OK) {
        return err;
    }
    n = p->n_motors;
    nx = scratch->model.n_x;
    N = s->n_blocks;
    c->id = id;
    c->n_motors = n;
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
        c->i_m[i] = scratch->model.i_m[i];
        c->T_max_Nm[i] = (tbm_real_t)p->motor[i].T_max_Nm;
        c->T_min_Nm[i] = (tbm_real_t)p->motor[i].T_min_Nm;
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
        c->gauge[TBM_X_THETA_P(n, i)] = (tbm_real_t)c->i_m[i];
    }
    c->gauge[TBM_X_THETA_M(n)] = (tbm_real_t)1;
    /* L_y of (31): outputs and errors ordered [omega_p,1..n, omega_m]. */
    for (i = 0; i < n; ++i) {
        c->Ly[i * (n + 1) + i] = (tbm_real_t)s->correction_gain;
        c->Ly[n * (n + 1) + i] =
            (tbm_real_t)(s->correction_gain * s->correction_motor_side / ((double)n * c->i_m[i]));
    }
    c->Ly[n * (n + 1) + n] = (tbm_real_t)(s->correction_gain * (1.0 - s->correction_motor_side));
    c->ss_den = p->b_m;
    for (i = 0; i < n; ++i) {
        const tbm_motor_params_t *mp = &p->motor[i];
        const double bi = mp->b_d * mp->q * mp->q + mp->b_c;
        c->ss_den += c->i_m[i] * c->i_m[i] * bi;
        c->ss_num[i] = c->i_m[i] * mp->q;
        c->ss_twist_u[i] = mp->q / mp->k_t;
        c->ss_twist_w[i] = bi * c->i_m[i] / mp->k_t;
    }

    err = build_cost(a, scratch);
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
    a->phase = PHASE_INIT;
    return TBM_OK;
}

/* ---- online loop --------------------------------------------------------------------------- */

static int meas_finite(const tbm_meas_t *m, int n)
{
    int i;
    if (!isfinite(m->omega_m_rad_s) || !isfinite(m->load_Nm) || !isfinite(m->omega_ref_rad_s)) {
        return 0;
    }
    for (i = 0; i < n; ++i) {
        if (!isfinite(m->omega_p_rad_s[i])) {
            return 0;
        }
    }
    return 1;
}

tbm_err_t tbm_agent_reset(tbm_agent_t *a, const tbm_meas_t *m)
{
    tbm_agent_cache_t *c;
    double x[TBM_MAX_NX];
    double u, u_lo, u_hi;
    int i, n, r;

    if (a == NULL || m == NULL) {
        return TBM_ERR_NULL;
    }
    if (a->phase < PHASE_INIT) {
        return TBM_ERR_STATE;
    }
    c = &a->cache;
    n = c->n_motors;
    if (!meas_finite(m, n)) {
        return TBM_ERR_NUMERIC;
    }
    u_lo = 0.0;
    u_hi = 1e300;
    for (i = 0; i < n; ++i) {
        u_lo = (double)c->T_min_Nm[i] > u_lo ? (double)c->T_min_Nm[i] : u_lo;
        u_hi = (double)c->T_max_Nm[i] < u_hi ? (double)c->T_max_Nm[i] : u_hi;
    }
    /* The equal torque on all motors that holds the measured speed against the measured load
     * (what the drive is applying at a steady start), and this agent's model at rest with it:
     * a DECENTRALIZED agent's model sees only its own motors and so rests at a lower speed. */
    u = (c->ss_den * (double)m->omega_m_rad_s + (double)m->load_Nm) / torque_gain(c, 1);
    u = u < u_lo ? u_lo : (u > u_hi ? u_hi : u);
    equilibrium(c, u, (double)m->load_Nm, x);
    for (i = 0; i < c->n_x; ++i) {
        a->work.x_pred[i] = (tbm_real_t)x[i];
    }
    for (i = 0; i < n; ++i) {
        a->work.u_prev_Nm[i] = (tbm_real_t)u;
    }
    a->work.load_Nm = m->load_Nm; /* tbm_agent_skip right after a reset integrates with it */
    for (r = 0; r < c->n_z; ++r) {
        a->sol.z[r] = (tbm_real_t)(u / (double)c->T_max_Nm[c->u_motor[c->offset + r]]);
    }
    a->phase = PHASE_READY;
    return TBM_OK;
}

tbm_err_t tbm_agent_begin(tbm_agent_t *a, const tbm_meas_t *m)
{
    tbm_agent_cache_t *c;
    tbm_agent_work_t *w;
    tbm_real_t *e;
    tbm_real_t th;
    int n, nx, ny, i, j, blk, no;
    tbm_err_t err;

    if (a == NULL || m == NULL) {
        return TBM_ERR_NULL;
    }
    if (a->phase < PHASE_INIT || a->phase == PHASE_SAMPLE) {
        return TBM_ERR_STATE; /* a sample must end (commit or skip) before the next begins */
    }
    c = &a->cache;
    w = &a->work;
    n = c->n_motors;
    nx = c->n_x;
    ny = n + 1;
    if (!meas_finite(m, n)) {
        return TBM_ERR_NUMERIC;
    }
    if (a->phase == PHASE_INIT) {
        err = tbm_agent_reset(a, m);
        if (err != TBM_OK) {
            return err;
        }
    }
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
    /* Warm start: the previous sequence shifted by one sample (shift_src[b] >= b, so in place). */
    no = c->n_own;
    for (blk = 0; blk < a->settings.n_blocks; ++blk) {
        const int src = c->shift_src[blk];
        for (i = 0; i < no; ++i) {
            a->sol.z[blk * no + i] = a->sol.z[src * no + i];
        }
    }
    a->phase = PHASE_SAMPLE;
    return TBM_OK;
}

tbm_err_t tbm_agent_iterate(tbm_agent_t *a, const tbm_real_t *U, tbm_real_t *U_out)
{
    tbm_agent_cache_t *c;
    tbm_agent_work_t *w;
    tbm_real_t dmax = (tbm_real_t)0;
    int r, nz, nu, lo, hi;
    tbm_err_t err;

    if (a == NULL || U_out == NULL || (U == NULL && a->settings.mode != TBM_MODE_DECENTRALIZED)) {
        return TBM_ERR_NULL;
    }
    if (a->phase != PHASE_SAMPLE) {
        return TBM_ERR_STATE;
    }
    c = &a->cache;
    w = &a->work;
    nz = c->n_z;
    nu = c->n_u;
    lo = c->offset;
    hi = c->offset + nz;
    /* f = f0 + Hc U: the other agents' latest sequences as known inputs (the columns before and
     * after the own block). */
    if (a->settings.mode != TBM_MODE_DECENTRALIZED) {
        tbm_la_gemv(c->Hc, nu, nz, lo, U, w->f0, w->f);
        tbm_la_gemv(c->Hc + hi, nu, nz, nu - hi, U + hi, w->f, w->f);
    } else {
        memcpy(w->f, w->f0, (size_t)nz * sizeof(tbm_real_t));
    }
    /* qp_online: stop at the count the warm start certifies (at most c->qp_iterations); else
     * exactly c->qp_iterations. */
    err = a->settings.qp_iterations == 0 && a->settings.qp_online
              ? tbm_qp_solve_certified(&c->qp, w->f, a->sol.z, c->qp_iterations, &w->qp, &w->qp_sol)
              : tbm_qp_solve(&c->qp, w->f, a->sol.z, c->qp_iterations, &w->qp, &w->qp_sol);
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
    return TBM_OK;
}

/* x(k+1|k) = A x(k|k-1) + B u(k) + E T_L(k): the independent model of (31). */
static tbm_err_t advance_model(tbm_agent_t *a, const tbm_real_t *torques_Nm)
{
    tbm_agent_cache_t *c;
    tbm_agent_work_t *w;
    tbm_real_t xn[TBM_MAX_NX];
    int n, nx, i, j;

    c = &a->cache;
    w = &a->work;
    n = c->n_motors;
    nx = c->n_x;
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
    a->phase = PHASE_READY;
    return TBM_OK;
}

tbm_err_t tbm_agent_commit(tbm_agent_t *a, const tbm_real_t *torques_Nm)
{
    if (a == NULL || torques_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (a->phase != PHASE_SAMPLE) {
        return TBM_ERR_STATE;
    }
    return advance_model(a, torques_Nm);
}

tbm_err_t tbm_agent_skip(tbm_agent_t *a, const tbm_real_t *torques_Nm)
{
    if (a == NULL || torques_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (a->phase < PHASE_READY) {
        return TBM_ERR_STATE;
    }
    return advance_model(a, torques_Nm);
}

tbm_err_t tbm_agent_first_torques(const tbm_agent_t *a, tbm_real_t *torques_Nm)
{
    int i;
    if (a == NULL || torques_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (a->phase < PHASE_READY) {
        return TBM_ERR_STATE;
    }
    for (i = 0; i < a->cache.n_own; ++i) {
        const int m = a->cache.own_motor[i];
        const tbm_real_t t = a->sol.z[i] * a->cache.T_max_Nm[m];
        /* z = T_min / T_max times T_max may round just below T_min */
        torques_Nm[i] = t < a->cache.T_min_Nm[m] ? a->cache.T_min_Nm[m] : (t > a->cache.T_max_Nm[m] ? a->cache.T_max_Nm[m] : t);
    }
    return TBM_OK;
}

tbm_err_t tbm_agent_info(const tbm_agent_t *a, tbm_agent_info_t *info)
{
    if (a == NULL || info == NULL) {
        return TBM_ERR_NULL;
    }
    if (a->phase < PHASE_INIT) {
        return TBM_ERR_STATE;
    }
    info->n_z = a->cache.n_z;
    info->L = a->cache.qp.L;
    info->mu = a->cache.qp.mu;
    info->condition = a->cache.qp.lambda_max / a->cache.qp.lambda_min;
    info->bound_iterations = a->cache.qp.bound_iterations;
    info->qp_iterations = a->cache.qp_iterations;
    info->certified = a->cache.qp_iterations >= a->cache.qp.bound_iterations;
    return TBM_OK;
}
