/* The hybrid A* search loop of nav.planner.hybrid_astar (HybridAStar._search_python), in C.

   Compiled on first use by nav.planner.native (ttutil.cbuild) and called through ctypes. The index
   enums D_* (doubles), I_* (integers) and A_* (arrays) are generated from the name lists in
   nav/planner/native.py and prepended to this file, so the two cannot disagree.

   Every step mirrors the Python loop operation for operation, in IEEE double arithmetic in the
   same order (no -ffast-math, no FMA contraction): the same nodes in the same order, so the same
   path. Python's float floor division and modulo and CPython's math.hypot are reproduced exactly
   (py_floordiv, py_mod, py_hypot); NumPy's hypot is the C library's. */

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846 /* the double nearest pi, as math.pi */
#endif

#define ST_FOUND_STRAIGHT 1
#define ST_FOUND_SHOT 2
#define ST_BUDGET -1
#define ST_TIME -2
#define ST_EXHAUSTED -3
#define ST_KEY_RANGE -4
#define ST_NODES_FULL -5

static const double TWO_PI = 2.0 * M_PI;

/* ---- Python float semantics ------------------------------------------------------------------ */
static double py_mod(double vx, double wx) {
    double mod = fmod(vx, wx);
    if (mod) {
        if ((wx < 0) != (mod < 0)) mod += wx;
    } else {
        mod = copysign(0.0, wx);
    }
    return mod;
}

static double py_floordiv(double vx, double wx) {
    double mod = fmod(vx, wx);
    double div = (vx - mod) / wx;
    double fd;
    if (mod) {
        if ((wx < 0) != (mod < 0)) div -= 1.0;
    }
    if (div) {
        fd = floor(div);
        if (div - fd > 0.5) fd += 1.0;
    } else {
        fd = copysign(0.0, vx / wx);
    }
    return fd;
}

static double wrap(double a) { return py_mod(a + M_PI, TWO_PI) - M_PI; }

/* CPython 3.8+ math.hypot (vector_norm, two coordinates): error-free products and sums */
static double py_hypot(double a, double b) {
    double va = fabs(a), vb = fabs(b);
    if (isnan(va) || isnan(vb)) return (isinf(va) || isinf(vb)) ? INFINITY : NAN;
    double mx = va > vb ? va : vb;
    if (isinf(mx)) return mx;
    if (mx == 0.0) return mx;
    int max_e;
    frexp(mx, &max_e);
    if (max_e < -1023) return DBL_MIN * py_hypot(a / DBL_MIN, b / DBL_MIN);
    double scale = ldexp(1.0, -max_e);
    double csum = 1.0, frac1 = 0.0, frac2 = 0.0;
    double vec[2] = {va, vb};
    for (int i = 0; i < 2; i++) {
        double x = vec[i] * scale;
        double hi = x * x, lo = fma(x, x, -hi);
        double s = csum + hi, slo = (csum - s) + hi;
        csum = s;
        frac1 += lo;
        frac2 += slo;
    }
    double h = sqrt(csum - 1.0 + (frac1 + frac2));
    double hi = -h * h, lo = fma(-h, h, -hi);
    double s = csum + hi, slo = (csum - s) + hi;
    csum = s;
    frac1 += lo;
    frac2 += slo;
    double x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- Dubins (nav.planner.dubins._best_word_scalar) --------------------------------------------- */
static int dubins_best(const double *st, const double *goal, double r, double *out_tpq) {
    double dx = goal[0] - st[0], dy = goal[1] - st[1];
    double d = py_hypot(dx, dy) / r;
    double theta = d > 0 ? py_mod(atan2(dy, dx), TWO_PI) : 0.0;
    double alpha = py_mod(st[2] - theta, TWO_PI);
    double beta = py_mod(goal[2] - theta, TWO_PI);
    double sa = sin(alpha), sb = sin(beta), ca = cos(alpha), cb = cos(beta);
    double c_ab = cos(alpha - beta);
    double d2 = d * d;
    int best = -1;
    double best_len = INFINITY;
    double p2, tmp, p, t, q, tmp0, phi;
#define CONSIDER(k, T, P, Q)                  \
    do {                                      \
        double t_ = (T), p_ = (P), q_ = (Q);  \
        double tot = t_ + p_ + q_;            \
        if (tot < best_len) {                 \
            best = (k);                       \
            best_len = tot;                   \
            out_tpq[0] = t_;                  \
            out_tpq[1] = p_;                  \
            out_tpq[2] = q_;                  \
        }                                     \
    } while (0)
    p2 = 2 + d2 - 2 * c_ab + 2 * d * (sa - sb); /* LSL */
    if (p2 >= 0) {
        tmp = atan2(cb - ca, d + sa - sb);
        CONSIDER(0, py_mod(tmp - alpha, TWO_PI), sqrt(p2), py_mod(beta - tmp, TWO_PI));
    }
    p2 = 2 + d2 - 2 * c_ab + 2 * d * (sb - sa); /* RSR */
    if (p2 >= 0) {
        tmp = atan2(ca - cb, d - sa + sb);
        CONSIDER(1, py_mod(alpha - tmp, TWO_PI), sqrt(p2), py_mod(tmp - beta, TWO_PI));
    }
    p2 = -2 + d2 + 2 * c_ab + 2 * d * (sa + sb); /* LSR */
    if (p2 >= 0) {
        p = sqrt(p2);
        tmp = atan2(-ca - cb, d + sa + sb) - atan2(-2.0, p);
        CONSIDER(2, py_mod(tmp - alpha, TWO_PI), p, py_mod(tmp - py_mod(beta, TWO_PI), TWO_PI));
    }
    p2 = -2 + d2 + 2 * c_ab - 2 * d * (sa + sb); /* RSL */
    if (p2 >= 0) {
        p = sqrt(p2);
        tmp = atan2(ca + cb, d - sa - sb) - atan2(2.0, p);
        CONSIDER(3, py_mod(alpha - tmp, TWO_PI), p, py_mod(beta - tmp, TWO_PI));
    }
    tmp0 = (6.0 - d2 + 2 * c_ab + 2 * d * (sa - sb)) / 8.0; /* RLR */
    if (fabs(tmp0) <= 1) {
        phi = atan2(ca - cb, d - sa + sb);
        p = py_mod(TWO_PI - acos(tmp0), TWO_PI);
        t = py_mod(alpha - phi + py_mod(p / 2.0, TWO_PI), TWO_PI);
        q = py_mod(alpha - beta - t + py_mod(p, TWO_PI), TWO_PI);
        CONSIDER(4, t, p, q);
    }
    tmp0 = (6.0 - d2 + 2 * c_ab + 2 * d * (sb - sa)) / 8.0; /* LRL */
    if (fabs(tmp0) <= 1) {
        phi = atan2(ca - cb, d + sa - sb);
        p = py_mod(TWO_PI - acos(tmp0), TWO_PI);
        t = py_mod(-alpha - phi + p / 2.0, TWO_PI);
        q = py_mod(py_mod(beta, TWO_PI) - alpha - t + py_mod(p, TWO_PI), TWO_PI);
        CONSIDER(5, t, p, q);
    }
#undef CONSIDER
    return best;
}

static double dubins_length(const double *st, const double *goal, double r) {
    double tpq[3];
    if (dubins_best(st, goal, r, tpq) < 0) return INFINITY;
    return (tpq[0] + tpq[1] + tpq[2]) * r;
}

static const int WORDS[6][3] = {{1, 0, 1}, {-1, 0, -1}, {1, 0, -1}, {-1, 0, 1}, {-1, 1, -1}, {1, -1, 1}};

/* ---- the search context ------------------------------------------------------------------------ */
typedef struct {
    const double *D;
    const int64_t *I;
    void **A;
    double *sx, *sy, *syaw, *skap, *sarc, *sth; /* scratch for segments */
    int64_t cap;
} Ctx;

#define DV(n) (c->D[D_##n])
#define IV(n) (c->I[I_##n])
#define AD(n) ((double *)c->A[A_##n])

/* FootprintChecker.lookup: world point -> clearance (floor, +1 for the padding ring) */
static double lookup_world(const Ctx *c, double x, double y) {
    int64_t nx = IV(nx), ny = IV(ny);
    int64_t ix = (int64_t)floor((x - DV(x0)) * DV(inv_res)) + 1;
    int64_t iy = (int64_t)floor((y - DV(y0)) * DV(inv_res)) + 1;
    if (ix > nx + 1) ix = nx + 1;
    if (ix < 0) ix = 0;
    if (iy > ny + 1) iy = ny + 1;
    if (iy < 0) iy = 0;
    return AD(padded)[iy * (nx + 2) + ix];
}

/* FootprintChecker._lookup_cells: padded-cell units, truncation toward zero */
static inline double lookup_cells(const Ctx *c, double fx, double fy) {
    int64_t nx = IV(nx), ny = IV(ny);
    int64_t ix = (int64_t)fx, iy = (int64_t)fy;
    if (ix > nx + 1) ix = nx + 1;
    if (ix < 0) ix = 0;
    if (iy > ny + 1) iy = ny + 1;
    if (iy < 0) iy = 0;
    return AD(padded)[iy * (nx + 2) + ix];
}

static double theta_lookup_w(const Ctx *c, double theta0, int64_t *row) {
    double u = (theta0 + M_PI) / DV(dtheta);
    int64_t i = (int64_t)u, n_theta = IV(n_theta);
    if (i < 0) i = 0;
    if (i > n_theta - 2) i = n_theta - 2;
    *row = i;
    return u - (double)i;
}

/* nav.planner.trailer.theta_along_arc on arc lengths s[0..n) (relative to the segment start) */
static void theta_along_arc(double theta0, double kappa, const double *s, int64_t n, double l_fh, double l_hr,
                            double *out) {
    if (kappa == 0.0) {
        double t0 = tan(0.5 * theta0);
        for (int64_t i = 0; i < n; i++) out[i] = 2.0 * atan(t0 * exp(-s[i] / l_hr));
        return;
    }
    double th = theta0, s_now = 0.0;
    double a = kappa, b = l_fh * kappa / l_hr, cc = 1.0 / l_hr;
#define F(t) (a + b * cos(t) - cc * sin(t))
    for (int64_t i = 0; i < n; i++) {
        double s_target = s[i];
        while (s_now < s_target - 1e-12) {
            double rem = s_target - s_now;
            double h = rem < 0.05 ? rem : 0.05;
            double k1 = F(th);
            double k2 = F(th + 0.5 * h * k1);
            double k3 = F(th + 0.5 * h * k2);
            double k4 = F(th + h * k3);
            th += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0;
            s_now += h;
        }
        out[i] = th;
    }
#undef F
}

/* _MoverCheck.clearance for one sample: (distance - radii) to every mover at time t, over the
   circles at (wx[j], wy[j]); +inf beyond the horizon */
static double mover_clear(const Ctx *c, const double *wx, const double *wy, int64_t n_circ, double t, double radius) {
    const double *m = AD(movers);
    int64_t n_mv = IV(n_movers);
    double out = INFINITY;
    int far = t > DV(mv_horizon);
    for (int64_t q = 0; q < n_mv; q++) {
        const double *o = m + 5 * q;
        double px = o[0] + o[3] * t, py = o[1] + o[4] * t;
        double d = INFINITY;
        for (int64_t j = 0; j < n_circ; j++) {
            double v = hypot(wx[j] - px, wy[j] - py);
            if (v < d || isnan(v)) d = v;
        }
        d = d - (radius + o[2] + DV(mv_r0) + DV(mv_rate) * t);
        double e = far ? INFINITY : d;
        if (e < out || isnan(e)) out = e;
    }
    return out;
}

/* _MoverCheck.segment_clear: the segment in the scratch (zeta = yaw - sth where trailer_aware) at
   times t0 + arcs / v_f keeps the margin to every mover */
static int segment_clear(Ctx *c, int64_t n, int trailer_aware, double t0) {
    double vf = DV(mv_vf), margin = DV(safety_margin);
    int any_near = 0;
    for (int64_t k = 0; k < n; k++)
        if (t0 + c->sarc[k] / vf <= DV(mv_horizon)) any_near = 1;
    if (!any_near) return 1;
    const double *voff = AD(v_off), *toff = AD(t_off);
    int64_t nvc = IV(n_vc), ntc = IV(n_tc);
    double wx[64], wy[64];
    double mv_v = INFINITY, mv_t = INFINITY;
    for (int64_t k = 0; k < n; k++) {
        double t = t0 + c->sarc[k] / vf;
        double co = cos(c->syaw[k]), si = sin(c->syaw[k]);
        for (int64_t j = 0; j < nvc; j++) {
            wx[j] = c->sx[k] + voff[j] * co;
            wy[j] = c->sy[k] + voff[j] * si;
        }
        double v = mover_clear(c, wx, wy, nvc, t, DV(r_vehicle));
        if (v < mv_v || isnan(v)) mv_v = v;
        if (trailer_aware) {
            double zeta = c->syaw[k] - c->sth[k];
            double cz = cos(zeta), sz = sin(zeta);
            double hx = c->sx[k] - DV(l_fh) * co, hy = c->sy[k] - DV(l_fh) * si;
            for (int64_t j = 0; j < ntc; j++) {
                wx[j] = hx + toff[j] * cz;
                wy[j] = hy + toff[j] * sz;
            }
            double w = mover_clear(c, wx, wy, ntc, t, DV(r_trailer));
            if (w < mv_t || isnan(w)) mv_t = w;
        }
    }
    if (!(mv_v >= margin)) return 0;
    if (trailer_aware && !(mv_t >= margin)) return 0;
    return 1;
}

/* HybridAStar._check_segment: poses in c->sx/sy/syaw, kappas c->skap, arcs c->sarc; with movers
   (I_n_movers > 0) the segment starts at time t0 */
static int check_segment(Ctx *c, int64_t n, double theta0, int trailer_aware, double theta_max, double t0) {
    const double *voff = AD(v_off);
    int64_t nvc = IV(n_vc), ntc = IV(n_tc);
    double margin = DV(safety_margin), rv = DV(r_vehicle), rt = DV(r_trailer);
    for (int64_t k = 0; k < n; k++) {
        double co = cos(c->syaw[k]), si = sin(c->syaw[k]);
        double m = INFINITY;
        for (int64_t j = 0; j < nvc; j++) {
            double v = lookup_world(c, c->sx[k] + voff[j] * co, c->sy[k] + voff[j] * si);
            if (v < m || isnan(v)) m = v;
        }
        if (!(m - rv >= margin)) return 0;
    }
    if (!trailer_aware) return IV(n_movers) > 0 ? segment_clear(c, n, 0, t0) : 1;
    double l_fh = DV(l_fh), l_pivot = DV(l_pivot), l_hr = DV(l_hr);
    int64_t start = 0;
    double theta = theta0, s_base = 0.0;
    double *rel = c->sth + c->cap; /* second half of the scratch */
    while (start < n) {
        int64_t end = start;
        while (end + 1 < n && c->skap[end + 1] == c->skap[start]) end++;
        for (int64_t k = start; k <= end; k++) rel[k - start] = c->sarc[k] - s_base;
        theta_along_arc(theta, c->skap[start], rel, end - start + 1, l_fh, l_pivot, c->sth + start);
        theta = c->sth[end];
        s_base = c->sarc[end];
        start = end + 1;
    }
    double bound = fabs(theta0) > theta_max ? fabs(theta0) : theta_max; /* Python max(theta_max, |theta0|) */
    for (int64_t k = 0; k < n; k++)
        if (fabs(c->sth[k]) > bound) return 0;
    const double *toff = AD(t_off_raw);
    for (int64_t k = 0; k < n; k++) {
        double zeta = c->syaw[k] - c->sth[k];
        double cz = cos(zeta), sz = sin(zeta);
        double xr = c->sx[k] - l_fh * cos(c->syaw[k]) - l_hr * cz;
        double yr = c->sy[k] - l_fh * sin(c->syaw[k]) - l_hr * sz;
        double m = INFINITY;
        for (int64_t j = 0; j < ntc; j++) {
            double v = lookup_world(c, xr + toff[j] * cz, yr + toff[j] * sz);
            if (v < m || isnan(v)) m = v;
        }
        if (!(m - rt >= margin)) return 0;
    }
    return IV(n_movers) > 0 ? segment_clear(c, n, 1, t0) : 1;
}

/* HybridAStar._shot (mv None): does the Dubins shot from (x, y, yaw, zeta) to the pre-goal pass? */
static int shot_ok(Ctx *c, double x, double y, double yaw, double zeta, int trailer_aware, double theta_max,
                   double t0) {
    double st[3] = {x, y, yaw}, tpq[3];
    const double *goal = &DV(gx);
    double r = DV(r_shot), ds = DV(path_spacing);
    int w = dubins_best(st, goal, r, tpq);
    if (w < 0) return 0;
    int64_t n_all = 0;
    double s0 = 0.0;
    for (int seg = 0; seg < 3; seg++) {
        int turn = WORDS[w][seg];
        double length = tpq[seg] * r;
        if (length <= 1e-12) continue;
        int64_t n = (int64_t)ceil(length / ds);
        if (n < 1) n = 1;
        if (n_all + n > c->cap) return -1; /* longer than the scratch: the caller falls back */
        double kappa = (double)turn / r;
        double lx = 0, ly = 0, lyaw = yaw;
        double sy0 = sin(yaw), cy0 = cos(yaw);
        for (int64_t k = 1; k <= n; k++) {
            double s = length * (double)k / (double)n;
            double px, py, pyaw;
            if (turn == 0) {
                px = x + s * cy0;
                py = y + s * sy0;
                pyaw = yaw;
            } else {
                pyaw = yaw + kappa * s;
                px = x + (sin(pyaw) - sy0) / kappa;
                py = y - (cos(pyaw) - cy0) / kappa;
            }
            c->sx[n_all] = px;
            c->sy[n_all] = py;
            c->syaw[n_all] = pyaw;
            c->skap[n_all] = kappa;
            c->sarc[n_all] = s0 + s;
            n_all++;
            lx = px;
            ly = py;
            lyaw = pyaw;
        }
        s0 += length;
        x = lx;
        y = ly;
        yaw = lyaw;
    }
    if (n_all == 0) return 1;
    return check_segment(c, n_all, wrap(st[2] - zeta), trailer_aware, theta_max, t0);
}

/* HybridAStar._straight_to (mv None) */
static int straight_ok(Ctx *c, double x, double y, double yaw, double zeta, int trailer_aware, double theta_max,
                       double t0) {
    const double *goal = &DV(gx);
    double d = py_hypot(goal[0] - x, goal[1] - y);
    int64_t n = (int64_t)ceil(d / DV(path_spacing));
    if (n == 0) return 1;
    if (n > c->cap) return -1;
    double dyaw = wrap(goal[2] - yaw);
    for (int64_t k = 1; k <= n; k++) {
        double t = (double)k / (double)n;
        c->sx[k - 1] = x + t * (goal[0] - x);
        c->sy[k - 1] = y + t * (goal[1] - y);
        c->syaw[k - 1] = yaw + t * dyaw;
        c->skap[k - 1] = 0.0;
        c->sarc[k - 1] = t * d;
    }
    return check_segment(c, n, wrap(yaw - zeta), trailer_aware, theta_max, t0);
}

/* HybridAStar._goal_tail: at the pre-goal already (a straight piece closes it), else the Dubins shot
   when near or when the straight line looks open. ST_FOUND_STRAIGHT / ST_FOUND_SHOT for the tail
   that passes, 0 for none, -1 where the scratch is too short (the caller hands the search back). */
static int goal_tail(Ctx *c, double x, double y, double yaw, double zeta, double d_goal, double cell_h,
                     int64_t expansions, double t_go) {
    const int trailer_aware = (int)IV(trailer_aware);
    for (int shot = 0; shot < 2; shot++) {
        int due = shot ? (d_goal <= DV(shot_always) ||
                          (expansions % IV(shot_every) == 0 && cell_h <= 1.05 * d_goal + 2.0 * DV(cell_m)))
                       : (d_goal <= DV(goal_tol) && fabs(wrap(yaw - DV(gyaw))) <= DV(goal_yaw_tol));
        if (!due) continue;
        int r = shot ? shot_ok(c, x, y, yaw, zeta, trailer_aware, DV(theta_max), t_go)
                     : straight_ok(c, x, y, yaw, zeta, trailer_aware, DV(theta_max), t_go);
        if (r < 0) return -1;
        if (r) return shot ? ST_FOUND_SHOT : ST_FOUND_STRAIGHT;
    }
    return 0;
}

/* ---- heap of (f, node) ordered like Python tuples ------------------------------------------------ */
static inline int heap_less(const double *hf, const int64_t *hi, int64_t a, int64_t b) {
    return hf[a] < hf[b] || (hf[a] == hf[b] && hi[a] < hi[b]);
}

static void heap_push(double *hf, int64_t *hi, int64_t *n, double f, int64_t node) {
    int64_t k = (*n)++;
    hf[k] = f;
    hi[k] = node;
    while (k > 0) {
        int64_t p = (k - 1) / 2;
        if (!heap_less(hf, hi, k, p)) break;
        double tf = hf[k];
        hf[k] = hf[p];
        hf[p] = tf;
        int64_t ti = hi[k];
        hi[k] = hi[p];
        hi[p] = ti;
        k = p;
    }
}

static int64_t heap_pop(double *hf, int64_t *hi, int64_t *n) {
    int64_t top = hi[0];
    int64_t m = --(*n);
    hf[0] = hf[m];
    hi[0] = hi[m];
    int64_t k = 0;
    for (;;) {
        int64_t l = 2 * k + 1, r = l + 1, s = k;
        if (l < m && heap_less(hf, hi, l, s)) s = l;
        if (r < m && heap_less(hf, hi, r, s)) s = r;
        if (s == k) break;
        double tf = hf[k];
        hf[k] = hf[s];
        hf[s] = tf;
        int64_t ti = hi[k];
        hi[k] = hi[s];
        hi[s] = ti;
        k = s;
    }
    return top;
}

/* _Problem.key_of: (hitch bin, yaw bin, y cell, x cell); -1 where Python would index out of range
   (numpy wraps negatives down to -n_keys) */
static int64_t key_of(const Ctx *c, double x, double y, double yaw, double zeta) {
    int64_t ix = (int64_t)py_floordiv(x - DV(ox), DV(cell_m));
    int64_t iy = (int64_t)py_floordiv(y - DV(oy), DV(cell_m));
    int64_t yb = IV(yaw_bins), hb = IV(hitch_bins);
    int64_t iyaw = (int64_t)py_floordiv(py_mod(yaw, TWO_PI), DV(yaw_res));
    iyaw = ((iyaw % yb) + yb) % yb;
    int64_t ith = 0;
    if (hb > 1) {
        ith = (int64_t)py_floordiv(wrap(yaw - zeta) + DV(theta_max), DV(hitch_res));
        if (ith > hb - 1) ith = hb - 1;
        if (ith < 0) ith = 0;
    }
    int64_t n_keys = IV(n_keys);
    int64_t k = ((ith * yb + iyaw) * IV(ncy) + iy) * IV(ncx) + ix;
    if (k < 0) k += n_keys;
    if (k < 0 || k >= n_keys) return -1;
    return k;
}

static inline int64_t clampi(int64_t v, int64_t lo, int64_t hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* The search. Node arrays (capacity I_max_nodes) hold the start as node 0 on entry. out[0] status,
   out[1] expansions, out[2] final node, out[3] number of nodes. */
int64_t tt_search(const double *D, const int64_t *I, void **A, int64_t *out) {
    Ctx cc, *c = &cc;
    c->D = D;
    c->I = I;
    c->A = A;
    c->cap = I[I_scratch];
    double *scratch = (double *)A[A_scratch]; /* 7 * cap doubles */
    c->sx = scratch;
    c->sy = scratch + c->cap;
    c->syaw = scratch + 2 * c->cap;
    c->skap = scratch + 3 * c->cap;
    c->sarc = scratch + 4 * c->cap;
    c->sth = scratch + 5 * c->cap; /* and the relative arcs after it */

    double *px = AD(px), *py = AD(py), *pyaw = AD(pyaw), *pz = AD(pz), *pg = AD(pg), *pt = AD(pt);
    const double *node_sign = AD(node_sign), *s_samp = AD(s_samp);
    const int64_t n_movers = IV(n_movers);
    int64_t *parent = (int64_t *)A[A_parent], *pk = (int64_t *)A[A_pk], *depth = (int64_t *)A[A_depth];
    uint8_t *closed = (uint8_t *)A[A_closed]; /* 0 unseen, 1 open (best_g valid), 2 closed */
    double *best_g = AD(best_g), *hf = AD(heap_f);
    int64_t *hi = (int64_t *)A[A_heap_i];
    const double *h2d = AD(h2d);
    const double *dx = AD(dx), *dy = AD(dy), *dyaw = AD(dyaw), *vxs = AD(vx), *vys = AD(vy);
    const double *hxs = AD(hx), *hys = AD(hy), *t_off = AD(t_off), *signs = AD(signs);
    const double *base_cost = AD(base_cost), *change_cost = AD(change_cost), *table = AD(theta_table);
    const int64_t n_prim = IV(n_prim), n_samp = IV(n_samp), nvc = IV(n_vc), ntc = IV(n_tc);
    const int64_t ncx = IV(ncx), ncy = IV(ncy), max_nodes = IV(max_nodes);
    const int trailer_aware = (int)IV(trailer_aware), prim_rev = (int)IV(prim_rev);
    const double ox = DV(ox), oy = DV(oy), cell_m = DV(cell_m);
    const double gx = DV(gx), gy = DV(gy);
    const double theta_max = DV(theta_max), theta_rev = DV(theta_rev);
    const double inv = DV(inv_res), x0 = DV(x0), y0 = DV(y0);
    const double r_vehicle = DV(r_vehicle), r_trailer = DV(r_trailer);
    const double clear_w = DV(clear_w), clear_pref = DV(clear_pref), hw = DV(heuristic_weight);
    const double deadline = DV(deadline);
    const int64_t max_exp = IV(max_expansions), shot_every = IV(shot_every), relax = IV(start_relax_depth);
    const int64_t ps = n_samp; /* per-primitive stride of (n_prim, n_samp) arrays */

    double need[64], clear[64], th[64 * 64], tch[64 * 64];
    int ok[64];
    if (n_prim > 64 || n_samp > 64 || nvc > 64 || ntc > 64) {
        out[0] = ST_NODES_FULL;
        return 0;
    }
    int64_t n_nodes = 1, heap_n = 0, expansions = 0, status = ST_EXHAUSTED, final = -1;
    heap_push(hf, hi, &heap_n, 0.0, 0);

    while (heap_n > 0) {
        if (expansions >= max_exp) {
            status = ST_BUDGET;
            break;
        }
        if (expansions % 64 == 0 && now_s() > deadline) {
            status = ST_TIME;
            break;
        }
        int64_t i = heap_pop(hf, hi, &heap_n);
        double x = px[i], y = py[i], yaw = pyaw[i], zeta = pz[i], g = pg[i], t_node = pt[i];
        if (i) {
            int64_t k = key_of(c, x, y, yaw, zeta);
            if (k < 0) {
                status = ST_KEY_RANGE;
                break;
            }
            if (closed[k] == 2) continue;
            closed[k] = 2;
        }
        expansions++;

        double t_go = t_node + ((n_movers > 0 && node_sign[pk[i]] < 0) ? DV(mv_cusp) : 0.0);
        double d_goal = py_hypot(gx - x, gy - y);
        int64_t cy_ = clampi((int64_t)py_floordiv(y - oy, cell_m), 0, ncy - 1);
        int64_t cx_ = clampi((int64_t)py_floordiv(x - ox, cell_m), 0, ncx - 1);
        int r = goal_tail(c, x, y, yaw, zeta, d_goal, h2d[cy_ * ncx + cx_], expansions, t_go);
        if (r < 0) {
            status = ST_NODES_FULL;
            break;
        }
        if (r > 0) {
            status = r;
            final = i;
            break;
        }

        /* expand all primitives */
        double co = cos(yaw), si = sin(yaw);
        double nb = depth[i] < relax ? DV(start_margin) : DV(safety_margin);
        double bx = (x - x0) * inv + 1.0, by = (y - y0) * inv + 1.0;
        double ci = co * inv, sii = si * inv;
        int any = 0;
        for (int64_t p = 0; p < n_prim; p++) {
            need[p] = nb;
            if (prim_rev && depth[i] >= relax && signs[p] < 0) need[p] = (DV(reverse_margin) > nb) ? DV(reverse_margin) : nb;
            double m = INFINITY;
            const double *lx = vxs + p * n_samp * nvc, *ly = vys + p * n_samp * nvc;
            for (int64_t q = 0; q < n_samp * nvc; q++) {
                double v = lookup_cells(c, bx + ci * lx[q] - sii * ly[q], by + sii * lx[q] + ci * ly[q]);
                if (v < m || isnan(v)) m = v;
            }
            clear[p] = m - r_vehicle;
            ok[p] = clear[p] >= need[p];
            any |= ok[p];
        }
        if (trailer_aware && any) {
            double theta0 = wrap(yaw - zeta);
            int64_t row;
            double w = theta_lookup_w(c, theta0, &row);
            const double *t0 = table + row * n_prim * n_samp, *t1 = t0 + n_prim * n_samp;
            double atheta0 = fabs(wrap(yaw - zeta));
            double bound_f = (atheta0 > theta_max) ? atheta0 : theta_max; /* Python max(theta_max, |.|) */
            for (int64_t p = 0; p < n_prim; p++) {
                for (int64_t k = 0; k < n_samp; k++) th[p * ps + k] = (1.0 - w) * t0[p * ps + k] + w * t1[p * ps + k];
                if (!ok[p]) continue;
                double m = INFINITY;
                for (int64_t k = 0; k < n_samp; k++) {
                    double cz = (yaw + dyaw[p * ps + k]) - th[p * ps + k];
                    double dz = cz - yaw;
                    double cdz = cos(dz), sdz = sin(dz);
                    double hx = hxs[p * ps + k], hy = hys[p * ps + k];
                    for (int64_t j = 0; j < ntc; j++) {
                        double ex = hx + t_off[j] * cdz, ey = hy + t_off[j] * sdz;
                        double v = lookup_cells(c, bx + ci * ex - sii * ey, by + sii * ex + ci * ey);
                        if (v < m || isnan(v)) m = v;
                    }
                }
                double ct = m - r_trailer;
                if (ct < clear[p] || isnan(ct)) clear[p] = ct;
                double bound = signs[p] < 0 ? theta_rev : bound_f;
                int all = 1;
                for (int64_t k = 0; k < n_samp; k++)
                    if (!(fabs(th[p * ps + k]) <= bound)) {
                        all = 0;
                        break;
                    }
                ok[p] = all && (clear[p] >= need[p]);
            }
        }
        if (n_movers > 0 && any) {
            /* arrival time at each sample; a cusp (direction change) costs a stop and a start */
            double wx[64], wy[64];
            for (int64_t p = 0; p < n_prim; p++) {
                if (!ok[p]) continue;
                int cusp = (signs[p] * node_sign[pk[i]]) < 0;
                double vel = signs[p] > 0 ? DV(mv_vf) : DV(mv_vr);
                double mcl = INFINITY;
                for (int64_t k = 0; k < n_samp; k++) {
                    double t = t_node + s_samp[k] / vel + DV(mv_cusp) * (double)cusp;
                    tch[p * ps + k] = t;
                    const double *lx = vxs + (p * n_samp + k) * nvc, *ly = vys + (p * n_samp + k) * nvc;
                    for (int64_t j = 0; j < nvc; j++) {
                        wx[j] = x + co * lx[j] - si * ly[j];
                        wy[j] = y + si * lx[j] + co * ly[j];
                    }
                    double v = mover_clear(c, wx, wy, nvc, t, r_vehicle);
                    if (v < mcl || isnan(v)) mcl = v;
                    if (trailer_aware) {
                        double cz = (yaw + dyaw[p * ps + k]) - th[p * ps + k];
                        double dz = cz - yaw;
                        double cdz = cos(dz), sdz = sin(dz);
                        double hx = hxs[p * ps + k], hy = hys[p * ps + k];
                        for (int64_t j = 0; j < ntc; j++) {
                            double ex = hx + t_off[j] * cdz, ey = hy + t_off[j] * sdz;
                            wx[j] = x + co * ex - si * ey;
                            wy[j] = y + si * ex + co * ey;
                        }
                        double w = mover_clear(c, wx, wy, ntc, t, r_trailer);
                        if (w < mcl || isnan(w)) mcl = w;
                    }
                }
                ok[p] = ok[p] && (mcl >= DV(safety_margin));
            }
        }
        int near_goal = d_goal <= DV(dubins_within) + DV(step_m);
        int64_t parent_kappa = pk[i];
        for (int64_t p = 0; p < n_prim; p++) {
            if (!ok[p]) continue;
            int64_t last = p * ps + n_samp - 1;
            double ex = x + co * dx[last] - si * dy[last];
            double ey = y + si * dx[last] + co * dy[last];
            double eyaw = yaw + dyaw[last];
            int64_t hxi = clampi((int64_t)py_floordiv(ex - ox, cell_m), 0, ncx - 1);
            int64_t hyi = clampi((int64_t)py_floordiv(ey - oy, cell_m), 0, ncy - 1);
            double h = h2d[hyi * ncx + hxi];
            if (near_goal && py_hypot(gx - ex, gy - ey) <= DV(dubins_within)) {
                double st[3] = {ex, ey, eyaw};
                double dl = dubins_length(st, &DV(gx), DV(r_heur));
                if (dl > h) h = dl;
            }
            double nr = 1.0 - clear[p] / clear_pref;
            double near_cost = clear_w * (nr > 0.0 || isnan(nr) ? nr : 0.0);
            if (!isfinite(h)) continue;
            double ez = trailer_aware ? (eyaw - th[last]) : eyaw;
            int64_t kk = key_of(c, ex, ey, eyaw, ez);
            if (kk < 0) {
                status = ST_KEY_RANGE;
                goto done;
            }
            if (closed[kk] == 2) continue;
            double gn = g + base_cost[p] + change_cost[parent_kappa * n_prim + p] + near_cost;
            if (closed[kk] == 1 && gn >= best_g[kk]) continue; /* 0: never reached, best_g = inf */
            best_g[kk] = gn;
            closed[kk] = 1;
            if (n_nodes >= max_nodes) {
                status = ST_NODES_FULL;
                goto done;
            }
            int64_t nn = n_nodes++;
            px[nn] = ex;
            py[nn] = ey;
            pyaw[nn] = eyaw;
            pz[nn] = ez;
            pg[nn] = gn;
            pt[nn] = n_movers > 0 ? tch[last] : 0.0;
            parent[nn] = i;
            pk[nn] = p;
            depth[nn] = depth[i] + 1;
            heap_push(hf, hi, &heap_n, gn + hw * h, nn);
        }
    }
done:
    out[0] = status;
    out[1] = expansions;
    out[2] = final;
    out[3] = n_nodes;
    return 0;
}
