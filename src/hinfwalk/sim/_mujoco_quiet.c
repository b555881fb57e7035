/* The MuJoCo engine's quiet samples in C (hinfwalk.sim.mujoco, MuJoCoSimulator._advance).

   A quiet sample is one that MuJoCoSimulator._sample would take on its fast path: single support, the
   stance foot on the ground, the swing foot clear of the ground, away from the Poincare section, no
   velocity-dependent force, no impact flag (sensor noise comes drawn ahead, one row per logged sample). This file does such samples one after the other with no Python
   between them: the project state from MuJoCo's qpos/qvel, the compiled sensor and controller (CasADi's
   generated functions, called through their C interface), the motor commands, the swing foot's patch, the
   sample's MuJoCo steps, the feet's contact states and the end-of-sample fall tests. It stops before a
   sample that needs Python (hw_run returns HW_PYTHON), after a sample whose fall tests fire (HW_CHECK: Python
   decides) or in which MuJoCo became unstable (HW_UNSTABLE).

   Every number is computed with the same floating-point operations, in the same order, as the Python code
   it replaces (compiled with -ffp-contract=off and without the sin/cos builtins, so that the compiler
   neither fuses nor merges them): a run is bitwise the run of the Python loop. A decision that depends on a
   dot product (the section test: NumPy's summation order is not this file's) is left to Python when it is
   within 1e-12 of its threshold. */
#include <math.h>
#include <mujoco/mujoco.h>

#include "_hw_call.h"
typedef void (*hw_step_fn)(const mjModel* m, mjData* d);

#define HW_MAXN 32
#define HW_MAXC 16

enum { HW_DONE = 0, HW_PYTHON = 1, HW_UNSTABLE = 2, HW_CHECK = 3 };

typedef struct {
    /* MuJoCo */
    const mjModel* m;
    mjData* d;
    hw_step_fn mj_step;
    /* the compiled sensor (t, x, taup, s, noise, flag, offset) -> (y, s_next) and controller
       (t, h, y, flag, z) -> (tau, z_next[, diagnostics]) */
    HwCall sensor, ctrl;
    int sensor_n_out, ctrl_n_out;
    /* sizes */
    int n, n_u, n_y, n_z, n_s, n_diag, nsub, n_link, link0, n_noise;
    /* constants */
    double h, dt, off_time, rooty0, foot_x, foot_y, hip_x, hip_y, foot_radius, patch_half_z, hidden, buried;
    double strike_min_x, max_slip, hip_min, t_max, max_step_time, section;
    int section_on, scuffing_ignored;
    int fast_idx[2][HW_MAXN];
    double fast_sign[2][HW_MAXN], fast_t[2][HW_MAXN];
    int chain_len[2];
    int chain_idx[2][HW_MAXC];
    double chain_ang[2][HW_MAXC], chain_ox[2][HW_MAXC], chain_oy[2][HW_MAXC];
    double phase_row[HW_MAXN];
    int ctrl_index[2][HW_MAXN];
    double ctrl_sign[2][HW_MAXN];
    int patch_mocap[2];
    /* scratch (Python's buffers) */
    double *x, *y, *s_next, *tau, *z_next, *diag, *noise, *zero_offset; /* noise: (rows, n_noise), drawn ahead */
    /* the run's state (in and out; NaN stands for Python's None) */
    double t, t_step_start, zero_since[2], both_zero_since, airborne, fn_max, slip_max, slip_ref[2], pen;
    double foothold[2], ground[4]; /* ground: foothold x, y and the tangents ahead, behind */
    double flag;
    int k, step, stance, on[2], airborne_events, readings, unloaded, double_support, done;
    double *taup, *s, *z;
    /* the log: row i of each block is sample i of this call */
    int cap, rows;
    double *log_t, *log_x, *log_tau, *log_grf, *log_z, *log_y, *log_d;
} HwLoop;

/* _Layout._foot: centre (x, y) and velocity of foot `leg` down the torso-rooted chain */
static void foot_state(const HwLoop* L, const double* P, const double* V, int leg, double out[4]) {
    double b = P[2] + M_PI / 2, w = V[2];
    double px = P[0], py = P[1], vx = V[0], vy = V[1];
    for (int i = 0; i < L->chain_len[leg]; i++) {
        double c = cos(b), sn = sin(b);
        double ox = L->chain_ox[leg][i], oy = L->chain_oy[leg][i];
        double rx = c * ox - sn * oy, ry = sn * ox + c * oy;
        double px1 = px + rx, py1 = py + ry, vx1 = vx - w * ry, vy1 = vy + w * rx;
        px = px1, py = py1, vx = vx1, vy = vy1;
        b += L->chain_ang[leg][i] + P[L->chain_idx[leg][i]];
        w += V[L->chain_idx[leg][i]];
    }
    double c = cos(b), sn = sin(b);
    double rx = c * L->foot_x - sn * L->foot_y, ry = sn * L->foot_x + c * L->foot_y;
    out[0] = px + rx;
    out[1] = py + ry;
    out[2] = vx - w * ry;
    out[3] = vy + w * rx;
}

/* _Layout.project_x: x = (q, dq) of stance leg s, and the stance foot's centre */
static void project_x(const HwLoop* L, const double* P, const double* V, int s, double* x, double fe[2]) {
    int n = L->n;
    double a0 = P[2] - L->rooty0, da0 = V[2];
    for (int k = 1; k < n; k++) {
        int idx = L->fast_idx[s][k - 1];
        double sign = L->fast_sign[s][k - 1], tk = L->fast_t[s][k - 1];
        double qk = sign * P[idx], dqk = sign * V[idx];
        x[k] = qk;
        x[n + k] = dqk;
        a0 -= tk * qk;
        da0 -= tk * dqk;
    }
    x[0] = a0;
    x[n] = da0;
    double f[4];
    foot_state(L, P, V, s, f);
    fe[0] = f[0];
    fe[1] = f[1];
}

static double ground_height(const HwLoop* L, double x) {
    double xf = L->ground[0], yf = L->ground[1];
    return yf + (x >= xf ? L->ground[2] : L->ground[3]) * (x - xf);
}

/* MuJoCoSimulator._follow */
static void follow(HwLoop* L, int leg, const double fw[4], double x_stance) {
    double y = ground_height(L, fw[0]);
    if (L->scuffing_ignored && (fw[0] - x_stance <= L->strike_min_x || fw[1] < y - L->buried)) y = y + L->hidden;
    double* p = L->d->mocap_pos + 3 * L->patch_mocap[leg];
    p[0] = fw[0];
    p[1] = 0.0;
    p[2] = y - L->foot_radius - L->patch_half_z;
}

/* MuJoCoSimulator._foot_forces: per MuJoCo leg (tangential, normal) */
static void foot_forces(const HwLoop* L, double F[2][2]) {
    const mjtNum* s = L->d->sensordata;
    F[0][0] = -s[0];
    F[0][1] = -s[2];
    F[1][0] = -s[3];
    F[1][1] = -s[5];
}

/* MuJoCoSimulator._contact_update */
static void contact_update(HwLoop* L, double F[2][2], double tj) {
    double off_time = L->off_time - 1e-12;
    for (int i = 0; i < 2; i++) {
        if (F[i][1] > 0.0) {
            L->zero_since[i] = NAN;
            L->on[i] = 1;
        } else {
            if (isnan(L->zero_since[i])) L->zero_since[i] = tj;
            if (L->on[i] && tj + L->dt - L->zero_since[i] >= off_time) L->on[i] = 0;
        }
    }
    if (F[0][1] <= 0.0 && F[1][1] <= 0.0) {
        if (isnan(L->both_zero_since)) L->both_zero_since = tj;
    } else if (!isnan(L->both_zero_since)) {
        if (tj - L->both_zero_since >= off_time) {
            L->airborne += tj - L->both_zero_since;
            L->airborne_events += 1;
        }
        L->both_zero_since = NAN;
    }
}

static double py_max(double a, double b) { return b > a ? b : a; } /* Python's max(a, b) */

static int near(double a, double b) { return fabs(a - b) <= 1e-12; }

/* Whether the sample at the current state is quiet (MuJoCoSimulator._needs_fine_steps is False, decided
   without doubt); fw: the swing foot's state */
static int quiet(const HwLoop* L, const double* P, const double* V, const double* x, double fw[4]) {
    int n = L->n, w = 1 - L->stance;
    if (L->double_support || L->done || L->flag != 0.0 || !L->on[L->stance]) return 0;
    foot_state(L, P, V, w, fw);
    double clearance = fw[1] - ground_height(L, fw[0]);
    double vdown = py_max(0.0, -fw[3]);
    double h = L->h;
    if (clearance < 1e-3 + 2.0 * h * vdown + 0.5 * 9.81 * h * h * 4.0) return 0;
    if (L->section_on) {
        double theta = 0.0, dtheta = 0.0;
        for (int i = 0; i < n; i++) {
            theta += L->phase_row[i] * x[i];
            dtheta += L->phase_row[i] * x[n + i];
        }
        double u = theta - L->section, top = 2.0 * h * fabs(dtheta) + 1e-6;
        if (near(u, 0.0) || near(u, top)) return 0; /* Python decides */
        if (0.0 <= u && u <= top) return 0;
    }
    return 1;
}

/* The end-of-sample tests of MuJoCoSimulator._check_falls (slip and penetration updated); 1 if one fires or
   is within 1e-12 of firing */
static int check_falls(HwLoop* L) {
    const mjtNum *P = L->d->qpos, *V = L->d->qvel;
    double fe[2];
    project_x(L, P, V, L->stance, L->x, fe);
    double slip = fabs((fe[0] - L->slip_ref[0]) + L->foot_radius * (L->x[0] - L->slip_ref[1]));
    L->slip_max = py_max(L->slip_max, slip);
    L->pen = py_max(L->pen, L->foothold[1] - fe[1]);
    double b = P[2] + M_PI / 2;
    double hip_h = (P[1] + sin(b) * L->hip_x + cos(b) * L->hip_y) - L->foothold[1];
    int fire = L->slip_max > L->max_slip || near(L->slip_max, L->max_slip);
    fire |= hip_h < L->hip_min || near(hip_h, L->hip_min);
    for (int i = 0; i < L->n_link; i++) fire |= L->d->sensordata[L->link0 + i] != 0.0;
    int w = 1 - L->stance;
    if (L->scuffing_ignored && !L->double_support && !L->on[w]) {
        double fw[4];
        foot_state(L, P, V, w, fw);
        double ahead = fw[0] - fe[0], below = fw[1] - (ground_height(L, fw[0]) - L->buried);
        fire |= (ahead > L->strike_min_x || near(ahead, L->strike_min_x)) && (below < 0.0 || near(below, 0.0));
    }
    fire |= L->t + L->h > L->t_max + 1e-12 || near(L->t + L->h, L->t_max + 1e-12);
    fire |= L->t + L->h - L->t_step_start > L->max_step_time || near(L->t + L->h - L->t_step_start, L->max_step_time);
    return fire;
}

static void call(const HwCall* c) { c->fn(c->arg, c->res, c->iw, c->w, c->mem); }

/* Up to `max_samples` quiet samples; L->rows: how many were logged. */
/* sizeof(HwLoop) and the offsets of its fields (in order), to check the Python side's mirror */
#include <stddef.h>
#define HW_OFF(f) (long)offsetof(HwLoop, f)
int hw_layout(long* out) {
    long v[] = {sizeof(HwLoop), HW_OFF(sensor), HW_OFF(ctrl), HW_OFF(n), HW_OFF(h), HW_OFF(section_on),
                HW_OFF(fast_idx), HW_OFF(chain_len), HW_OFF(phase_row), HW_OFF(ctrl_index), HW_OFF(patch_mocap),
                HW_OFF(x), HW_OFF(t), HW_OFF(flag), HW_OFF(k), HW_OFF(taup), HW_OFF(cap), HW_OFF(log_t),
                HW_OFF(log_d)};
    int count = (int)(sizeof(v) / sizeof(v[0]));
    for (int i = 0; i < count; i++) out[i] = v[i];
    return count;
}

int hw_run(HwLoop* L, int max_samples) {
    mjData* d = L->d;
    int n = L->n, nu = L->n_u;
    double fw[4];
    L->rows = 0;
    if (max_samples > L->cap) max_samples = L->cap;
    for (int i = 0; i < max_samples; i++) {
        const mjtNum *P = d->qpos, *V = d->qvel;
        double fe[2];
        project_x(L, P, V, L->stance, L->x, fe);
        if (!quiet(L, P, V, L->x, fw)) return HW_PYTHON;
        /* sensor, then controller (the impact flag is 0 in a quiet sample) */
        double zero = 0.0;
        const double** a = L->sensor.arg;
        double** r = L->sensor.res;
        a[0] = &L->t, a[1] = L->x, a[2] = L->taup, a[3] = L->s, a[4] = L->noise + (long)L->rows * L->n_noise, a[5] = &zero;
        a[6] = L->zero_offset;
        r[0] = L->y, r[1] = L->s_next;
        for (int j = 2; j < L->sensor_n_out; j++) r[j] = 0; /* generated code skips a null output */
        call(&L->sensor);
        a = L->ctrl.arg, r = L->ctrl.res;
        a[0] = &L->t, a[1] = &L->h, a[2] = L->y, a[3] = &zero, a[4] = L->z;
        r[0] = L->tau, r[1] = L->z_next;
        for (int j = 2; j < L->ctrl_n_out; j++) r[j] = (j == 2 && L->n_diag) ? L->diag : 0;
        call(&L->ctrl);
        for (int j = 0; j < nu; j++)
            if (!isfinite(L->tau[j])) return HW_PYTHON; /* Python ends the run (a non-finite torque) */
        /* the sample's log row */
        int row = L->rows;
        L->log_t[row] = L->t;
        for (int j = 0; j < 2 * n; j++) L->log_x[row * 2 * n + j] = L->x[j];
        for (int j = 0; j < nu; j++) L->log_tau[row * nu + j] = L->tau[j];
        for (int j = 0; j < L->n_z; j++) L->log_z[row * L->n_z + j] = L->z[j];
        for (int j = 0; j < L->n_y; j++) L->log_y[row * L->n_y + j] = L->y[j];
        for (int j = 0; j < L->n_diag; j++) L->log_d[row * L->n_diag + j] = L->diag[j];
        L->rows = row + 1;
        for (int j = 0; j < nu; j++) {
            int m = L->ctrl_index[L->stance][j];
            d->ctrl[j] = L->ctrl_sign[L->stance][j] * L->tau[m];
        }
        int w = 1 - L->stance;
        if (!L->on[w]) {
            double x_stance = 0.0;
            if (L->scuffing_ignored) {
                double fs[4];
                foot_state(L, P, V, L->stance, fs);
                x_stance = fs[0];
            }
            follow(L, w, fw, x_stance);
        }
        /* MuJoCoSimulator._fast_steps */
        double F[2][2], F1[2][2];
        L->mj_step(L->m, d);
        foot_forces(L, F);
        L->log_grf[row * 2] = F[L->stance][0];
        L->log_grf[row * 2 + 1] = F[L->stance][1];
        double fn0 = F[L->stance][1];
        for (int j = 1; j < L->nsub; j++) L->mj_step(L->m, d);
        foot_forces(L, F1);
        double total = 0.0;
        for (int j = 0; j < L->m->nq; j++) total += d->qpos[j];
        if (d->warning[mjWARN_BADQACC].number > 0 || !isfinite(total)) return HW_UNSTABLE;
        double fn = L->fn_max;
        fn = py_max(fn, fn0);
        fn = py_max(fn, F1[0][1]);
        fn = py_max(fn, F1[1][1]);
        L->fn_max = fn;
        L->readings += 2;
        L->unloaded += (fn0 <= 0.0) + (F1[L->stance][1] <= 0.0);
        contact_update(L, F, L->t);
        contact_update(L, F1, L->t + (double)(L->nsub - 1) * L->dt);
        /* the end of the sample (no touchdown in a quiet sample) */
        L->t = L->t + (double)L->nsub * L->dt;
        L->k += 1;
        for (int j = 0; j < nu; j++) L->taup[j] = L->tau[j];
        for (int j = 0; j < L->n_s; j++) L->s[j] = L->s_next[j];
        for (int j = 0; j < L->n_z; j++) L->z[j] = L->z_next[j];
        if (check_falls(L)) return HW_CHECK;
    }
    return HW_DONE;
}
