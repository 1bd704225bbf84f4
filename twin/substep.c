/* The twin's per-tick logic in C (twin.native). Per low-level tick: the storage box's sliding feet
 * (twin.slider.Slider.refresh), the castor tyres' tilt refresh (twin.tyre.TiltRefresh), the low level
 * (twin.lowlevel.LowLevel.update), the limit sub-stepping (Twin._near_limit), the physics steps and the contact latch
 * (twin.collision.CollisionMonitor.latch); at the end of a control tick: the kinematics, the trailer tyres' contact
 * loads with the friction they imply (twin.castors.WheelLoads.refresh, Twin._apply_tyre_load_friction) and the drive
 * tyres' slip (Twin._drive_slip_m_s). The same IEEE operations in the same order as the Python (the oracle): libm's
 * tan, atan2, tanh, pow, hypot, as Python's math module and numpy's hypot call them; built with -ffp-contract=off (no
 * fused multiply-add). Layout of the integer / double / state arrays: the I_, D_, S_, L_ enums below (twin/native.py
 * builds them). */
#include <math.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>

#define TT_PI 3.14159265358979323846 /* Python's math.pi */

enum {
    I_SUB,       /* physics steps per low-level tick */
    I_FINE,      /* limit_substeps */
    I_HITCH_Q,   /* hitch yaw qpos address */
    I_ROOT_DOF,  /* free joint's first dof */
    I_SA_L, I_SA_R, I_PA_L, I_PA_R, I_IA_L, I_IA_R, I_WD_L, I_WD_R,
    I_NTILT,     /* castor tyres with a tilt equality */
    I_NWHEEL,    /* trailer tyres (WheelLoads) */
    I_NCASTOR,   /* of which with a swivel */
    I_NTARGET,   /* tyre-friction targets (geom + its pairs), one per trailer tyre, 0: none written */
    I_NPAIR_T,   /* pairs of those targets in all */
    I_BASE_BODY, /* the vehicle's body (its heading: the body speed of the health monitor) */
    I_HEAD       /* then: tilt spin dofs, tilt eqs (NTILT each); wheel geoms, wheel spin dofs (NWHEEL);
                    castor wheel index, castor swivel dof (NCASTOR); drive geoms (2), drive bodies (2), drive
                    roots (2); per target: its wheel, its geom, its pair count; the pairs (NPAIR_T) */
};
enum {
    D_L, D_TF, D_TR, D_R, D_STEP_RAD, D_STEP_V, D_KI_DT, D_I_MAX,
    D_DT, D_DT_FINE, D_FINE_HITCH, D_FINE_SPEED2, D_V_SIGN,
    D_C_RR, D_REF, D_EXP_M1, D_PRELOAD, D_ARM, D_MU_P, D_MU_LO, D_MU_HI, D_FLOOR, D_JACK_LIMIT,
    D_HEAD      /* then: tilt radii, tilt -sigma (NTILT each); wheel radii (NWHEEL); swivel scales (NCASTOR);
                   material scale of each target's ground-contact slot (NTARGET) */
};
/* state: the low level's; the end of a control tick's outputs (rim and body speed, drive slip, 1: diverged); then
 * the trailer tyres' loads */
enum { S_DREF, S_VREF, S_IL, S_IR, S_STOPPED, S_RIM, S_BODY, S_SLIP, S_DIVERGED, S_LOADS };

static double clip(double x, double s) { return x > s ? s : (x < -s ? -s : x); }

static double fold(double a) {
    /* atan2 keeps the sign of the numerator; fold into (-pi/2, pi/2) (ackermann_wheel_angles) */
    double h = TT_PI / 2;
    if (a > h) return a - TT_PI;
    if (a < -h) return a + TT_PI;
    return a;
}

static void low_level(const mjModel* m, mjData* d, const long* iv, const double* dv, double* st, double v_cmd,
                      double delta_cmd) {
    double s = dv[D_STEP_RAD], d_ref = st[S_DREF];
    double err = delta_cmd - d_ref;
    d_ref += s < err ? s : (err < -s ? -s : err);
    double sv = dv[D_STEP_V], v_ref = st[S_VREF];
    double ev = v_cmd - v_ref;
    v_ref += sv < ev ? sv : (ev < -sv ? -sv : ev);
    st[S_DREF] = d_ref;
    st[S_VREF] = v_ref;
    double i_l = st[S_IL], i_r = st[S_IR];
    int stopped = v_cmd == 0.0 && v_ref == 0.0;
    if (stopped && st[S_STOPPED] == 0.0) i_l = i_r = 0.0;
    st[S_STOPPED] = stopped ? 1.0 : 0.0;
    double l = dv[D_L];
    double t = tan(d_ref), half = 0.5 * dv[D_TF];
    double left = fold(atan2(l * t, l - half * t)), right = fold(atan2(l * t, l + half * t));
    double k = 0.5 * dv[D_TR] * tan(d_ref) / l;
    double w = v_ref / dv[D_R];
    double w_l = w * (1.0 - k), w_r = w * (1.0 + k);
    mjtNum* ctrl = d->ctrl;
    ctrl[iv[I_SA_L]] = left;
    ctrl[iv[I_SA_R]] = right;
    ctrl[iv[I_PA_L]] = w_l;
    ctrl[iv[I_PA_R]] = w_r;
    double kk = dv[D_KI_DT], im = dv[D_I_MAX];
    i_l = i_l + kk * (w_l - d->qvel[iv[I_WD_L]]);
    i_r = i_r + kk * (w_r - d->qvel[iv[I_WD_R]]);
    i_l = clip(i_l, im);
    i_r = clip(i_r, im);
    st[S_IL] = i_l;
    st[S_IR] = i_r;
    ctrl[iv[I_IA_L]] = i_l;
    ctrl[iv[I_IA_R]] = i_r;
    (void)m;
}

/* The sliding feet's friction actuators from their contact loads and slip speeds (twin.slider.Slider.refresh).
 * siv: nfeet, first actuator, then the feet's geoms; sdv: v_s, g dt; sst: refreshes, refreshes with every foot
 * loaded, then each foot's load, then each foot's (v_x, v_y). */
static void slider(mjModel* m, const mjData* d, const long* siv, const double* sdv, double* sst) {
    long n = siv[0], a0 = siv[1];
    const long* geoms = siv + 2;
    double* loads = sst + 2;
    double* slip = loads + n;
    for (long k = 0; k < n; k++) loads[k] = 0.0;
    for (int i = 0; i < d->ncon; i++) {
        const mjContact* c = d->contact + i;
        long k = 0; /* 1 + foot index summed over the two geoms (Slider's slot_of), 0: not a foot */
        for (long j = 0; j < n; j++) {
            if (geoms[j] == c->geom[0]) k += j + 1;
            if (geoms[j] == c->geom[1]) k += j + 1;
        }
        if (k && k <= n && c->efc_address >= 0) loads[k - 1] += d->efc_force[c->efc_address];
    }
    int all = 1;
    for (long k = 0; k < n; k++) {
        all = all && loads[k] != 0.0;
        slip[2 * k] = d->actuator_velocity[a0 + 2 * k];
        slip[2 * k + 1] = d->actuator_velocity[a0 + 2 * k + 1];
    }
    sst[0] += 1.0;
    sst[1] += all ? 1.0 : 0.0;
    double v_s = sdv[0], g_dt = sdv[1];
    for (long k = 0; k < n; k++) {
        double mu = m->geom_friction[3 * geoms[k]];
        double v_lin = mu * g_dt > v_s ? mu * g_dt : v_s;
        double vx = slip[2 * k], vy = slip[2 * k + 1];
        double sp = hypot(vx, vy);
        double f_max = mu * loads[k];
        double c = -(f_max / v_lin);
        long ax = a0 + 2 * k, ay = ax + 1;
        m->actuator_biasprm[ax * mjNBIAS + 2] = c;
        m->actuator_biasprm[ay * mjNBIAS + 2] = c;
        double lx = f_max, ly = f_max;
        if (!(sp < v_lin)) {
            lx = f_max * (fabs(vx) / sp);
            ly = f_max * (fabs(vy) / sp);
        }
        m->actuator_forcerange[2 * ax] = -lx;
        m->actuator_forcerange[2 * ax + 1] = lx;
        m->actuator_forcerange[2 * ay] = -ly;
        m->actuator_forcerange[2 * ay + 1] = ly;
    }
}



static double tick_loads(mjModel* m, mjData* d, const long* iv, const double* dv, double* st, double off_ground);

/* The end of a control tick (Twin._end_step): nothing where MuJoCo flagged a reset (S_DIVERGED: the caller raises);
 * else the kinematics of the current qpos / qvel (mj_step leaves them a physics step behind), the rim and body
 * speeds (Twin._update_health_and_loads), the drive slip and the trailer tyres' loads and friction. */
static void end_tick(mjModel* m, mjData* d, const long* iv, const double* dv, double* st) {
    if (d->warning[mjWARN_BADQPOS].number || d->warning[mjWARN_BADQVEL].number || d->warning[mjWARN_BADQACC].number) {
        st[S_DIVERGED] = 1.0;
        return;
    }
    st[S_DIVERGED] = 0.0;
    mj_kinematics(m, d);
    mj_comPos(m, d);
    mj_comVel(m, d);
    const mjtNum* q = d->qvel;
    const mjtNum* xm = d->xmat + 9 * iv[I_BASE_BODY];
    long a = iv[I_ROOT_DOF];
    double rim = 0.5 * dv[D_R] * (q[iv[I_WD_L]] + q[iv[I_WD_R]]);
    double body = q[a] * xm[0] + q[a + 1] * xm[3] + q[a + 2] * xm[6];
    st[S_RIM] = rim;
    st[S_BODY] = body;
    st[S_SLIP] = tick_loads(m, d, iv, dv, st, fabs(rim - body));
}

/* The contact latch (twin.collision.CollisionMonitor.latch) after a low-level tick's physics. lat: active, pair
 * capacity, ngeom, then (written) collision, self collision, pair count, then each geom's class (1 vehicle,
 * 2 trailer, 4 obstacle, 0 none), then the distinct pairs (min, max) latched. */
enum { L_ACTIVE, L_CAP, L_NGEOM, L_COLL, L_SELF, L_NPAIR, L_HEAD };

static void latch(const mjData* d, long hq, double limit, long* lat) {
    if (d->ncon == 0) return;
    const long* cls = lat + L_HEAD;
    long* pairs = lat + L_HEAD + lat[L_NGEOM];
    for (int i = 0; i < d->ncon; i++) {
        int a = d->contact[i].geom[0], b = d->contact[i].geom[1];
        long code = cls[a] | cls[b];
        if (code != (1 | 4) && code != (2 | 4) && code != (1 | 2)) continue;
        if (code == (1 | 2))
            lat[L_SELF] = 1;
        else
            lat[L_COLL] = 1;
        long lo = a < b ? a : b, hi = a < b ? b : a, k = 0;
        while (k < lat[L_NPAIR] && !(pairs[2 * k] == lo && pairs[2 * k + 1] == hi)) k++;
        if (k == lat[L_NPAIR] && k < lat[L_CAP]) {
            pairs[2 * k] = lo;
            pairs[2 * k + 1] = hi;
            lat[L_NPAIR] = k + 1;
        }
    }
    if (fabs(d->qpos[hq]) >= limit) lat[L_SELF] = 1;
}

/* MuJoCo's fatal errors (mju_error: e.g. its arena full) inside a call: back to the caller with the message
 * (tt_twin_error), which raises it as mujoco.FatalError, as the mujoco bindings do; MuJoCo's default handler would end
 * the process. The handler is installed for the call's duration; an error of another thread meanwhile is passed to
 * the handler that was there before (the default's behaviour where there was none). */
static _Thread_local jmp_buf* tt_jmp = NULL;
static _Thread_local char tt_msg[1024];
static void (*tt_prev_error)(const char*) = NULL;

static void tt_error(const char* msg) {
    if (tt_jmp != NULL) {
        strncpy(tt_msg, msg, sizeof tt_msg - 1);
        tt_msg[sizeof tt_msg - 1] = 0;
        longjmp(*tt_jmp, 1);
    }
    if (tt_prev_error != NULL && tt_prev_error != tt_error) {
        tt_prev_error(msg);
        return;
    }
    fprintf(stderr, "ERROR: %s\n", msg);
    exit(EXIT_FAILURE);
}

const char* tt_twin_error(void) { return tt_msg; }

static void run_substeps(mjModel* m, mjData* d, const long* iv, const double* dv, double* st, const long* siv,
                         const double* sdv, double* sst, long* lat, long n, double v_cmd, double delta_cmd, long end);

/* n low-level ticks at the setpoint (v_cmd, delta_cmd): per tick the sliding feet's friction, the tilt refresh,
 * the low level, the physics steps (finer near the limits) and, where active, the contact latch; then, if end,
 * the end of the control tick (end_tick). Returns 0, or 1 after a MuJoCo fatal error (tt_twin_error). */
int tt_twin_substeps(mjModel* m, mjData* d, const long* iv, const double* dv, double* st, const long* siv,
                     const double* sdv, double* sst, long* lat, long n, double v_cmd, double delta_cmd, long end) {
    jmp_buf env;
    jmp_buf* outer = tt_jmp;
    void (*prev)(const char*) = mju_user_error;
    if (setjmp(env)) { /* a fatal error in MuJoCo: the message is in tt_twin_error() */
        tt_jmp = outer;
        mju_user_error = prev;
        m->opt.timestep = dv[D_DT];
        return 1;
    }
    if (prev != tt_error) tt_prev_error = prev;
    tt_jmp = &env;
    mju_user_error = tt_error;
    run_substeps(m, d, iv, dv, st, siv, sdv, sst, lat, n, v_cmd, delta_cmd, end);
    tt_jmp = outer;
    mju_user_error = prev;
    return 0;
}

static void run_substeps(mjModel* m, mjData* d, const long* iv, const double* dv, double* st, const long* siv,
                         const double* sdv, double* sst, long* lat, long n, double v_cmd, double delta_cmd, long end) {
    long ntilt = iv[I_NTILT];
    const long* spin = iv + I_HEAD;
    const long* eq = spin + ntilt;
    const double* radius = dv + D_HEAD;
    const double* neg_sigma = radius + ntilt;
    long sub = iv[I_SUB], fine = iv[I_FINE], hq = iv[I_HITCH_Q], r = iv[I_ROOT_DOF];
    for (long it = 0; it < n; it++) {
        if (siv[0] > 0) slider(m, d, siv, sdv, sst);
        for (long j = 0; j < ntilt; j++)
            m->eq_data[eq[j] * mjNEQDATA + 1] = tanh(d->qvel[spin[j]] * radius[j] / dv[D_V_SIGN]) / neg_sigma[j];
        low_level(m, d, iv, dv, st, v_cmd, delta_cmd);
        const mjtNum* q = d->qvel;
        int near = fine > 1 && (fabs(d->qpos[hq]) > dv[D_FINE_HITCH] ||
                                q[r] * q[r] + q[r + 1] * q[r + 1] > dv[D_FINE_SPEED2]);
        if (near) {
            m->opt.timestep = dv[D_DT_FINE];
            for (long k = 0; k < sub * fine; k++) mj_step(m, d);
            m->opt.timestep = dv[D_DT];
        } else {
            for (long k = 0; k < sub; k++) mj_step(m, d);
        }
        if (lat[L_ACTIVE]) latch(d, hq, dv[D_JACK_LIMIT], lat);
    }
    if (end) end_tick(m, d, iv, dv, st);
}

/* Once per control tick, after the kinematics refresh: the trailer tyres' contact loads (into st) and the
 * swivel / rolling dry friction and load-sensitive tyre friction they imply (written only where
 * NTARGET > 0); returns the drive tyres' mean contact slip speed (off_ground for a tyre off the ground). */
static double tick_loads(mjModel* m, mjData* d, const long* iv, const double* dv, double* st, double off_ground) {
    long ntilt = iv[I_NTILT], nw = iv[I_NWHEEL], nc = iv[I_NCASTOR], nt = iv[I_NTARGET];
    const long* wgeom = iv + I_HEAD + 2 * ntilt;
    const long* wspin = wgeom + nw;
    const long* cidx = wspin + nw;
    const long* cdof = cidx + nc;
    const long* dgeom = cdof + nc;
    const long* dbody = dgeom + 2;
    const long* droot = dbody + 2;
    const long* targets = droot + 2;
    const double* wrad = dv + D_HEAD + 2 * ntilt;
    const double* sscale = wrad + nw;
    const double* mscale = sscale + nc;
    double* loads = st + S_LOADS;
    double slip[2] = {off_ground, off_ground};
    mjtNum f[6];
    for (long k = 0; k < nw; k++) loads[k] = 0.0;
    for (int i = 0; i < d->ncon; i++) {
        const mjContact* c = d->contact + i;
        int g1 = c->geom[0], g2 = c->geom[1];
        /* drive tyres: geom2 checked first, then geom1 (Twin._drive_slip_m_s) */
        int kd = g2 == dgeom[0] ? 0 : (g2 == dgeom[1] ? 1 : (g1 == dgeom[0] ? 0 : (g1 == dgeom[1] ? 1 : -1)));
        if (kd >= 0) {
            const mjtNum* cv = d->cvel + 6 * dbody[kd];
            const mjtNum* com = d->subtree_com + 3 * droot[kd];
            double r0 = c->pos[0] - com[0], r1 = c->pos[1] - com[1], r2 = c->pos[2] - com[2];
            double v0 = cv[3] + (cv[1] * r2 - cv[2] * r1), v1 = cv[4] + (cv[2] * r0 - cv[0] * r2),
                   v2 = cv[5] + (cv[0] * r1 - cv[1] * r0);
            double n0 = c->frame[0], n1 = c->frame[1], n2 = c->frame[2];
            double vn = v0 * n0 + v1 * n1 + v2 * n2;
            double t0 = v0 - vn * n0, t1 = v1 - vn * n1, t2 = v2 - vn * n2;
            slip[kd] = sqrt(t0 * t0 + t1 * t1 + t2 * t2);
        }
        /* trailer tyres: geom2's slot, else geom1's (WheelLoads.refresh) */
        long kw = -1;
        for (long k = 0; k < nw; k++)
            if (wgeom[k] == g2) { kw = k; break; }
        if (kw < 0)
            for (long k = 0; k < nw; k++)
                if (wgeom[k] == g1) { kw = k; break; }
        if (kw >= 0) {
            mj_contactForce(m, d, i, f);
            loads[kw] += f[0];
        }
    }
    if (nw > 0) {
        double c_rr = dv[D_C_RR], ref = dv[D_REF], e1 = dv[D_EXP_M1];
        for (long k = 0; k < nw; k++) {
            double x = 0.0 > loads[k] ? 0.0 : loads[k]; /* Python's max(load, 0.0), signed zero included */
            double q = pow(x / ref, e1);
            m->dof_frictionloss[wspin[k]] = wrad[k] * (c_rr * x * q);
        }
        for (long j = 0; j < nc; j++) {
            double x = 0.0 > loads[cidx[j]] ? 0.0 : loads[cidx[j]];
            m->dof_frictionloss[cdof[j]] = (dv[D_PRELOAD] + dv[D_ARM] * x) * sscale[j];
        }
        const long* tp = targets + 3 * nt;
        for (long j = 0; j < nt; j++) {
            long w = targets[3 * j], g = targets[3 * j + 1], np_ = targets[3 * j + 2];
            /* WheelLoads.mu_factors: min(max(f, lo), hi) */
            double fac = 1.0 + dv[D_MU_P] * (loads[w] / ref - 1.0);
            fac = dv[D_MU_LO] > fac ? dv[D_MU_LO] : fac;
            fac = dv[D_MU_HI] < fac ? dv[D_MU_HI] : fac;
            double mu = dv[D_FLOOR] * (mscale[j] * fac);
            m->geom_friction[3 * g] = mu;
            for (long p = 0; p < np_; p++) {
                m->pair_friction[5 * tp[p]] = mu;
                m->pair_friction[5 * tp[p] + 1] = mu;
            }
            tp += np_;
        }
    }
    return 0.5 * (slip[0] + slip[1]);
}
