/* Condensing of the MPC's Gauss-Newton subproblem in one call (nav.mpc.native; the numpy oracle is
 * nav.mpc.qp.Condenser.build, whose docstring and row layout this follows).
 *
 * Inputs are the compiled linearisation's output buffers as CasADi writes them (column-major
 * blocks per stage), the inputs U (column-major (nu, N) = [u_0; u_1; ...]) and the bounds; outputs
 * are the hard QP in DAQP's layout: H (nU x nU), g, the rows A (m x nU, row-major:
 * rate, hitch, yaw rate, obstacles) and bu / bl (nU simple bounds, then the m rows), clamped to
 * +-1e30 (DAQP's infinity), and the constraint values the soft QP and the report need.
 *
 * Sensitivities: S_0 = 0, S_{k+1} = A_k S_k + B_k E_k (row-major S_k, nx x nU, only the first nu k
 * columns of S_k are non-zero: causality). T_k = [S_k; E_k] restricted to the coordinates each term
 * depends on (the index arrays of nav.mpc.ocp). */
#include <math.h>
#include <stdint.h>
#include <string.h>

#define DAQP_INF 1e30

/* integer slots (iv), set once per MPC */
enum {
    I_NX, I_NU, I_N, I_NCS, I_NCT, I_NH, I_NHC, I_NHTC, I_NKEEP, I_OBS0, I_NOBS, I_ROW_HITCH, I_ROW_YAW,
    I_IDX /* then idx_cs (ncs), idx_ct (nct), idx_ht (nhtc), hs_state_cols (nhtc), hs_input_cols (nu) */
};
/* double slots (dv), per call */
enum { D_LEVENBERG, D_HITCH_MAX, D_YAW_MAX, D_YAW_MAX0, D_HAS_FIX, D_COUNT };
/* pointer slots (p) */
enum {
    P_A, P_B, P_HS, P_GS, P_HSV, P_JHS, P_HT, P_GT, P_HTV, P_JHT, /* lin outputs */
    P_U, P_UPREV, P_RATE, P_LB, P_UB, P_FIX,                      /* inputs, bounds */
    P_S, P_WORK,                                                  /* workspace */
    P_H, P_G, P_AQP, P_BU, P_BL, P_HITCH_VAL, P_YAW_VAL, P_OBS_VAL, /* outputs */
    P_COUNT
};

static double clampinf(double x) { return x > DAQP_INF ? DAQP_INF : (x < -DAQP_INF ? -DAQP_INF : x); }

int64_t tt_mpc_condense(const int64_t *iv, const double *dv, double *const *p) {
    const int64_t nx = iv[I_NX], nu = iv[I_NU], N = iv[I_N], ncs = iv[I_NCS], nct = iv[I_NCT];
    const int64_t nh = iv[I_NH], nhc = iv[I_NHC], nhtc = iv[I_NHTC], nk = iv[I_NKEEP];
    const int64_t obs0 = iv[I_OBS0], nobs = iv[I_NOBS], rh = iv[I_ROW_HITCH], ry = iv[I_ROW_YAW];
    const int64_t *idx_cs = iv + I_IDX, *idx_ct = idx_cs + ncs, *idx_ht = idx_ct + nct;
    const int64_t *hs_state = idx_ht + nhtc, *hs_input = hs_state + nhtc;
    const int64_t nU = nu * N;
    const double *A = p[P_A], *B = p[P_B], *Hs = p[P_HS], *gs = p[P_GS], *hsv = p[P_HSV], *Jhs = p[P_JHS];
    const double *Ht = p[P_HT], *gt = p[P_GT], *htv = p[P_HTV], *Jht = p[P_JHT];
    const double *U = p[P_U], *u_prev = p[P_UPREV], *rate = p[P_RATE], *lb = p[P_LB], *ub = p[P_UB];
    const double *fix = p[P_FIX];
    double *S = p[P_S], *W = p[P_WORK], *H = p[P_H], *g = p[P_G], *Aq = p[P_AQP];
    double *bu = p[P_BU], *bl = p[P_BL];
    double *hitch_val = p[P_HITCH_VAL], *yaw_val = p[P_YAW_VAL], *obs_val = p[P_OBS_VAL];
    const int64_t m = nU + 2 * N + N * nk;
    if (nk > nobs || nk > 64) return -1;

    /* --- sensitivities ----------------------------------------------------------------------- */
    /* only the columns read later are written: S_k's first nu (k + 1) (the last nu of them zero) */
    for (int64_t i = 0; i < nx; ++i)
        for (int64_t q = 0; q < nu; ++q) S[i * nU + q] = 0.0;
    for (int64_t k = 0; k < N; ++k) {
        const double *Ak = A + k * nx * nx, *Bk = B + k * nx * nu;
        const double *Sk = S + k * nx * nU;
        double *Sn = S + (k + 1) * nx * nU;
        const int64_t c = nu * k;
        for (int64_t i = 0; i < nx; ++i) {
            double *restrict row = Sn + i * nU;
            for (int64_t q = 0; q < c; ++q) row[q] = 0.0;
            for (int64_t j = 0; j < nx; ++j) {
                const double a = Ak[j * nx + i];
                if (a == 0.0) continue;
                const double *restrict srow = Sk + j * nU;
                for (int64_t q = 0; q < c; ++q) row[q] += a * srow[q];
            }
            for (int64_t q = 0; q < nu; ++q) row[c + q] = Bk[q * nx + i];
            if (k + 1 < N)
                for (int64_t q = 0; q < nu; ++q) row[c + nu + q] = 0.0;
        }
    }

    /* --- cost: H = sum_k T_k^T H_k T_k, g = sum_k T_k^T g_k (upper triangle, mirrored) ------- */
    memset(H, 0, sizeof(double) * (size_t)(nU * nU));
    memset(g, 0, sizeof(double) * (size_t)nU);
    /* W holds T_k restricted to the cost coordinates (ncs x nU), then M = H_k T (ncs x nU) */
    double *Tc = W, *Mt = W + ncs * nU;
    for (int64_t k = 0; k <= N; ++k) {
        const int64_t nr = k < N ? ncs : nct;
        const int64_t *idx = k < N ? idx_cs : idx_ct;
        const double *Hk = k < N ? Hs + k * ncs * ncs : Ht;
        const double *gk = k < N ? gs + k * ncs : gt;
        const int64_t c = k < N ? nu * (k + 1) : nU; /* non-zero columns of T_k */
        const double *Sk = S + k * nx * nU;
        for (int64_t r = 0; r < nr; ++r) {
            double *trow = Tc + r * nU;
            if (idx[r] < nx) {
                memcpy(trow, Sk + idx[r] * nU, sizeof(double) * (size_t)c);
            } else {
                memset(trow, 0, sizeof(double) * (size_t)c);
                trow[nu * k + (idx[r] - nx)] = 1.0;
            }
        }
        for (int64_t r = 0; r < nr; ++r) {
            double *restrict mrow = Mt + r * nU;
            memset(mrow, 0, sizeof(double) * (size_t)c);
            for (int64_t s = 0; s < nr; ++s) {
                const double h = Hk[s * nr + r];
                if (h == 0.0) continue;
                const double *restrict trow = Tc + s * nU;
                for (int64_t q = 0; q < c; ++q) mrow[q] += h * trow[q];
            }
        }
        for (int64_t r = 0; r < nr; ++r) {
            const double *trow = Tc + r * nU, *mrow = Mt + r * nU;
            for (int64_t a = 0; a < c; ++a) {
                const double t = trow[a];
                if (t == 0.0) continue;
                double *restrict hrow = H + a * nU;
                for (int64_t b = a; b < c; ++b) hrow[b] += t * mrow[b];
                g[a] += t * gk[r];
            }
        }
    }
    for (int64_t a = 0; a < nU; ++a) {
        H[a * nU + a] += dv[D_LEVENBERG];
        for (int64_t b = a + 1; b < nU; ++b) H[b * nU + a] = H[a * nU + b];
    }

    /* --- rows ------------------------------------------------------------------------------- */
    memset(Aq, 0, sizeof(double) * (size_t)(m * nU));
    double *blx = bl, *bux = bu, *bla = bl + nU, *bua = bu + nU;
    /* rate rows (k = 0: u_0 - u_{-1}) and the box */
    for (int64_t k = 0; k < N; ++k) {
        for (int64_t i = 0; i < nu; ++i) {
            const int64_t r = nu * k + i;
            Aq[r * nU + r] = 1.0;
            if (k > 0) Aq[r * nU + r - nu] = -1.0;
            const double du = U[r] - (k > 0 ? U[r - nu] : u_prev[i]);
            double lo = -rate[i] - du, hi = rate[i] - du;
            if (k == 0) {
                const double lo0 = fmin(u_prev[i] - rate[i], ub[i]) - u_prev[i];
                const double hi0 = fmax(u_prev[i] + rate[i], lb[i]) - u_prev[i];
                lo = lo0 - du;
                hi = hi0 - du;
            }
            double lx = lb[r] - U[r], ux = ub[r] - U[r];
            if (k == 0 && dv[D_HAS_FIX] != 0.0) {
                lo = -INFINITY;
                hi = INFINITY;
                lx = ux = fix[i] - U[r];
            }
            bla[r] = clampinf(lo);
            bua[r] = clampinf(hi);
            blx[r] = clampinf(lx);
            bux[r] = clampinf(ux);
        }
    }
    /* state rows of nodes k = 1..N: hitch, then the nk nearest obstacle pairs */
    const double hmax = dv[D_HITCH_MAX];
    for (int64_t k = 1; k <= N; ++k) {
        const double *hx = k < N ? hsv + k * nh : htv;
        const double *Sk = S + k * nx * nU;
        const int64_t c = nu * k;
        double jx[64];
        if (nhtc > 64) return -2;
        /* hitch row */
        for (int64_t cc = 0; cc < nhtc; ++cc)
            jx[cc] = k < N ? Jhs[k * nhc * nh + hs_state[cc] * nh + rh] : Jht[cc * nh + rh];
        const int64_t rhr = nU + (k - 1);
        double *arow = Aq + rhr * nU;
        for (int64_t cc = 0; cc < nhtc; ++cc) {
            const double *srow = Sk + idx_ht[cc] * nU;
            for (int64_t q = 0; q < c; ++q) arow[q] += jx[cc] * srow[q];
        }
        hitch_val[k - 1] = hx[rh];
        bla[rhr] = clampinf(-hmax - hx[rh]);
        bua[rhr] = clampinf(hmax - hx[rh]);
        /* obstacle rows: the nk smallest pair values (ties: the lower index) */
        int64_t chosen[64];
        for (int64_t s = 0; s < nk; ++s) {
            int64_t best = -1;
            for (int64_t j = 0; j < nobs; ++j) {
                int used = 0;
                for (int64_t t = 0; t < s; ++t) used |= chosen[t] == j;
                if (used) continue;
                if (best < 0 || hx[obs0 + j] < hx[obs0 + best]) best = j;
            }
            chosen[s] = best;
            const int64_t row = obs0 + best;
            for (int64_t cc = 0; cc < nhtc; ++cc)
                jx[cc] = k < N ? Jhs[k * nhc * nh + hs_state[cc] * nh + row] : Jht[cc * nh + row];
            const int64_t ro = nU + 2 * N + (k - 1) * nk + s;
            double *orow = Aq + ro * nU;
            for (int64_t cc = 0; cc < nhtc; ++cc) {
                const double *srow = Sk + idx_ht[cc] * nU;
                for (int64_t q = 0; q < c; ++q) orow[q] += jx[cc] * srow[q];
            }
            obs_val[(k - 1) * nk + s] = hx[row];
            bla[ro] = clampinf(-hx[row]);
            bua[ro] = DAQP_INF;
        }
    }
    /* yaw-rate rows on u_k, k = 0..N-1 (k = 0 relative to the input being applied) */
    for (int64_t k = 0; k < N; ++k) {
        const int64_t ryr = nU + N + k;
        for (int64_t i = 0; i < nu; ++i) Aq[ryr * nU + nu * k + i] = Jhs[k * nhc * nh + hs_input[i] * nh + ry];
        double bound = dv[D_YAW_MAX];
        if (k == 0 && !isnan(dv[D_YAW_MAX0])) bound = fmax(bound, dv[D_YAW_MAX0]);
        yaw_val[k] = hsv[k * nh + ry];
        bla[ryr] = clampinf(-bound - yaw_val[k]);
        bua[ryr] = clampinf(bound - yaw_val[k]);
    }
    return 0;
}
