/* The monolithic engine's time loop between observation points, in C (issue 26): the vehicle and
 * the joint coupled as master/engines/monolithic.py couples them, many internal steps per call,
 * every point recorded into rows the caller owns (master/engines/pair_loop.py runs it).
 *
 * No physics here.  The vehicle's contact and Zhai steps are the vehicle kernel's exported
 * functions (vehicle_fmu/c/kernel.c vk_evaluate, vk_advance_span), the joint's steps and output rows
 * the joint kernel's (mbej_fmu/c/kernel.c mbej_joint_step, mbej_joint_rows), called through function
 * pointers the caller takes from the two loaded libraries: the same compiled code the Python loop
 * calls, on the same arrays (the vehicle's state array at the offsets of vehicle_fmu/layout.py, the
 * joint's plan and its force input, output rows and weld rows).  What this file computes itself,
 * each as the Python loop does it, operation for operation (compiled with -ffp-contract=off, no fused
 * multiply-add):
 *   - the exchange at a point t_n = n h: the joint's output rows (y, ydot under the wheels, y_mon)
 *     copied into the vehicle's beam inputs at its time (Vehicle.set_beam), the contact evaluated;
 *   - the row recorded at t_n (the columns of master/coupling/history.py CHANNELS, t first; the axle
 *     positions as Vehicle.z_front, z_rear compute them);
 *   - the far-step rule at t_n (master/coupling/crossing.py FarSteps, but its last test, of the weld
 *     stresses, which the caller makes where this rule takes a far step);
 *   - the step to t_{n+1}: the force held over it, 1.5 F_n - 0.5 F_{n-1} (F_n alone on the first step
 *     and after a step of another length: algorithms.Algorithm.held_force with extrapolation 1), the
 *     vehicle's Zhai step, the joint's exact step (its flush of tiny coordinates every flush_every
 *     steps, as ModalStepper.step counts them).
 *
 * pair_loop_run returns at the first of: the last point recorded (PAIR_DONE); a point where the rule
 * takes a far step (PAIR_FAR: recorded, not stepped; the caller takes the far step and calls again);
 * max_rows points recorded (PAIR_CHUNK: the last one recorded, its step not taken); a failure of the
 * vehicle (PAIR_FAIL_CONTACT: the point not recorded; PAIR_FAIL_STEP: recorded, its step failed; the
 * vehicle's code in rc, its message in msg); a kernel refusing its plan (PAIR_EKERNEL).
 * No Python API: loaded with ctypes through cosim_common/ckernel.py as the two kernels are.
 *
 * The co-simulation's time loop is the second half of this file (fmi_loop_run): the same far-step rule
 * (far_rule_at) and held force between two FMUs' own FMI calls. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#define EXPORT __attribute__((visibility("default")))

#define LAYOUT_VERSION 2
#define N_WHEELS 4
#define N_CB 5
#define NF (N_WHEELS * N_CB) /* wheel forces and beam inputs, [w, i] wheel-major */
/* a row: t, z_front, z_rear, F_tire (4), F_beam (20), y_w (4), acc_w (4), a_patch (4), y_mon (5) */
#define ROW 44
enum { COL_T = 0, COL_ZF = 1, COL_ZR = 2, COL_FTIRE = 3, COL_FBEAM = 7, COL_YW = 27, COL_ACCW = 31, COL_APATCH = 35,
       COL_YMON = 39 };

enum { PAIR_DONE = 0, PAIR_FAR = 1, PAIR_CHUNK = 2, PAIR_FAIL_CONTACT = 3, PAIR_FAIL_STEP = 4, PAIR_EKERNEL = 5,
       PAIR_EARG = -1 };

typedef long (*evaluate_fn)(double *V, char *msg, long n);
typedef long (*advance_span_fn)(double *V, long n, double last, char *msg, long len);
typedef long (*joint_step_fn)(const int64_t *plan, double tiny);
typedef long (*joint_rows_fn)(const int64_t *plan, long first, long count, long weld);

/* The far-step rule's parameters (FarSteps): base steps of a far step (1: none), whether the tires must
 * be quiet, a patch's reach [m], the speed [m/s], the joint's width [m], FarSteps.Y_TOL [-] and WINDOW
 * [s], the static tire loads and |F - F_static| allowed [N], the axle positions where a tire's peak
 * counts [m] (-inf, inf: everywhere).  Both loops' structs hold one. */
typedef struct {
    int64_t far, tire_peaks;
    double reach, speed, W;
    double y_tol, window;
    double F_static[4], F_tol[4];
    double tire_lo, tire_hi;
} FarRule;

/* One coupled run; the caller fills everything but the block "carried" once, and reads the block after
 * every call (master/engines/pair_loop.py PairLoop mirrors this struct; the layout text checks it). */
typedef struct {
    /* the kernels' functions */
    evaluate_fn evaluate;
    advance_span_fn advance_span;
    joint_step_fn joint_step;
    joint_rows_fn joint_rows;
    /* the vehicle: its array, the offsets of the blocks read and written (vehicle_fmu/layout.py) */
    double *V;
    int64_t o_dt, o_zstart, o_speed, o_wheelbase, o_nsteps, o_stale, o_tset, o_tpart;
    int64_t o_x, o_acc, o_by, o_bv, o_fbeam, o_ftire, o_apatch;
    /* the joint: its plan, the force input a step takes (NF), its output rows (y, ydot, y_mon) */
    const int64_t *plan;
    double *f;
    const double *out;
    int64_t n_out;
    int64_t flush_every; /* ModalStepper.FLUSH_EVERY [-] */
    double tiny;         /* ModalStepper.TINY */
    const double *wout;  /* its weld rows (moments, bearing forces) */
    int64_t n_weld;      /* how many of them a point records (0: none) */
    /* the run: base step h [s], last point */
    double h;
    int64_t n_total;
    FarRule rule; /* the far-step rule's parameters (its fields are this struct's, by name) */
    /* carried from call to call */
    int64_t n;          /* the current point */
    int64_t joint_n;    /* the joint's step count (its flush) */
    int64_t last_m;     /* base steps of the last step */
    int64_t has_prev;   /* F_prev holds the force of the point before */
    int64_t observed;   /* the current point is recorded (its step comes next) */
    int64_t steps;      /* steps taken */
    double y_peak, loud_until; /* FarSteps' running peak of the monitor [m] and end of its loud window [s] */
    double F_prev[NF];
    /* out: rows recorded by the last call, the vehicle's error code and message */
    int64_t rows;
    int64_t rc;
    char *msg;
    int64_t msg_len;
} PairLoop;

#ifndef KERNEL_HASH
#define KERNEL_HASH "" /* set by the build: hash of this file (cosim_common/ckernel.py source_hash) */
#endif

#ifndef KERNEL_FLAGS
#define KERNEL_FLAGS "" /* set by the build: the compiler flags (cosim_common/ckernel.py flags_text) */
#endif

EXPORT const char *pair_loop_source_hash(void)
{
    return KERNEL_HASH;
}

EXPORT const char *pair_loop_build_flags(void)
{
    return KERNEL_FLAGS;
}

#define FIELD(name) {#name, (int)offsetof(PairLoop, name)}
#define RULE(name) {#name, (int)offsetof(PairLoop, rule.name)}

/* a struct's field and its byte offset, for the layout texts the Python side checks */
typedef struct {
    const char *name;
    int offset;
} Field;

/* the fields " name=offset" appended to a layout text begun with k characters; the text */
static const char *with_fields(char *text, size_t size, int k, const Field *fields, size_t n)
{
    for (size_t i = 0; i < n && k > 0 && (size_t)k < size; i++)
        k += snprintf(text + k, size - k, " %s=%d", fields[i].name, fields[i].offset);
    return text;
}

static const Field FIELDS[] = {
    FIELD(evaluate), FIELD(advance_span), FIELD(joint_step), FIELD(joint_rows), FIELD(V), FIELD(o_dt),
    FIELD(o_zstart), FIELD(o_speed), FIELD(o_wheelbase), FIELD(o_nsteps), FIELD(o_stale), FIELD(o_tset),
    FIELD(o_tpart), FIELD(o_x), FIELD(o_acc), FIELD(o_by), FIELD(o_bv), FIELD(o_fbeam), FIELD(o_ftire),
    FIELD(o_apatch), FIELD(plan), FIELD(f), FIELD(out), FIELD(n_out), FIELD(flush_every), FIELD(tiny),
    FIELD(wout), FIELD(n_weld), FIELD(h),
    FIELD(n_total), RULE(far), RULE(tire_peaks), RULE(reach), RULE(speed), RULE(W), RULE(y_tol),
    RULE(window), RULE(F_static), RULE(F_tol), RULE(tire_lo), RULE(tire_hi), FIELD(n), FIELD(joint_n),
    FIELD(last_m), FIELD(has_prev),
    FIELD(observed), FIELD(steps), FIELD(y_peak), FIELD(loud_until), FIELD(F_prev), FIELD(rows), FIELD(rc),
    FIELD(msg), FIELD(msg_len),
};

/* version, struct size, n_cb, row width and columns, then every field's byte offset in order */
EXPORT const char *pair_loop_layout(void)
{
    static char text[2048];
    int k = snprintf(text, sizeof text,
                     "version=%d size=%d n_cb=%d row=%d t=%d z_front=%d z_rear=%d F_tire=%d F_beam=%d y_w=%d "
                     "acc_w=%d a_patch=%d y_mon=%d",
                     LAYOUT_VERSION, (int)sizeof(PairLoop), N_CB, ROW, COL_T, COL_ZF, COL_ZR, COL_FTIRE, COL_FBEAM,
                     COL_YW, COL_ACCW, COL_APATCH, COL_YMON);
    return with_fields(text, sizeof text, k, FIELDS, sizeof FIELDS / sizeof FIELDS[0]);
}

/* Vehicle.t: n_steps dt + the compensated sum of the other steps [s] */
static double vehicle_time(const PairLoop *s)
{
    const double *V = s->V;
    return V[s->o_nsteps] * V[s->o_dt] + (V[s->o_tpart] + V[s->o_tpart + 1]);
}

/* the exchange at the current point and its row (and its n_weld weld rows): algorithms.Coupling.observe,
 * observers.Recording */
static long observe(PairLoop *s, double *row, double *weld)
{
    double *V = s->V;
    if (s->joint_rows(s->plan, 0, s->n_out, 0))
        return PAIR_EKERNEL;
    const double *y = s->out, *ydot = s->out + NF, *ymon = s->out + 2 * NF;
    for (int k = 0; k < NF; k++) {
        V[s->o_by + k] = y[k];
        V[s->o_bv + k] = ydot[k];
    }
    double tv = vehicle_time(s);
    V[s->o_tset] = tv; /* Vehicle.set_beam */
    V[s->o_stale] = 1.0;
    long rc = s->evaluate(V, s->msg, (long)s->msg_len);
    if (rc) {
        s->rc = rc;
        return PAIR_FAIL_CONTACT;
    }
    double zf = V[s->o_zstart] + V[s->o_speed] * tv; /* Vehicle.axle_positions */
    row[COL_T] = (double)s->n * s->h;
    row[COL_ZF] = zf;
    row[COL_ZR] = zf - V[s->o_wheelbase];
    for (int w = 0; w < N_WHEELS; w++) {
        row[COL_FTIRE + w] = V[s->o_ftire + w];
        row[COL_YW + w] = V[s->o_x + 3 + w];
        row[COL_ACCW + w] = V[s->o_acc + 3 + w];
        row[COL_APATCH + w] = V[s->o_apatch + w];
    }
    for (int k = 0; k < NF; k++)
        row[COL_FBEAM + k] = V[s->o_fbeam + k];
    for (int i = 0; i < N_CB; i++)
        row[COL_YMON + i] = ymon[i];
    if (s->n_weld > 0) { /* the stresses follow from them in Python (ModalStepper.weld_stresses) */
        if (s->joint_rows(s->plan, 0, s->n_weld, 1))
            return PAIR_EKERNEL;
        for (int64_t k = 0; k < s->n_weld; k++)
            weld[k] = s->wout[k];
    }
    return PAIR_DONE;
}

/* FarSteps.__call__ at point n, time t (its quiet test runs at every point: the running peak y_peak and
 * the loud window's end loud_until are kept up), from the point's monitor deflections ymon (N_CB), tire
 * forces ftire (4) and axle positions zf, zr; the base steps of the next step */
static int64_t far_rule_at(const FarRule *r, double *y_peak, double *loud_until, int64_t n, int64_t n_total,
                           double h, double t, const double *ymon, const double *ftire, double zf, double zr)
{
    if (r->far <= 1)
        return 1;
    double y = fabs(ymon[0]);
    for (int i = 1; i < N_CB; i++) { /* np.abs(y_mon).max(): a NaN wins */
        double a = fabs(ymon[i]);
        if (a > y || isnan(a))
            y = a;
    }
    if (y > *y_peak)
        *y_peak = y;
    if (y > r->y_tol * *y_peak)
        *loud_until = t + r->window;
    int quiet = !(t < *loud_until);
    double travel = r->speed * (double)r->far * h;
    if (quiet && r->tire_peaks)
        for (int w = 0; w < N_WHEELS; w++) /* a tire not at rest counts if its axle can be in the window */
            if (!(fabs(ftire[w] - r->F_static[w]) <= r->F_tol[w])) {
                double z = w < 2 ? zf : zr;
                if (z + travel >= r->tire_lo && z <= r->tire_hi)
                    quiet = 0;
            }
    if (n + r->far > n_total || !quiet)
        return 1;
    for (int a = 0; a < 2; a++) {
        double z = a ? zr : zf;
        if (z + travel + r->reach > 0.0 && z - r->reach < r->W)
            return 1;
    }
    return r->far;
}

/* the rule at the point of a row of this loop */
static int64_t far_rule(PairLoop *s, const double *row)
{
    return far_rule_at(&s->rule, &s->y_peak, &s->loud_until, s->n, s->n_total, s->h, row[COL_T], row + COL_YMON,
                       row + COL_FTIRE, row[COL_ZF], row[COL_ZR]);
}

/* the rule alone at the point s->n of a row (tests/test_monolithic_c.py checks it against FarSteps) */
EXPORT long pair_loop_far_rule(PairLoop *s, const double *row)
{
    return (long)far_rule(s, row);
}

/* Jacobi.step over one base step: the held force, the vehicle's step, the joint's step */
static long step(PairLoop *s)
{
    double *V = s->V, F_now[NF];
    for (int k = 0; k < NF; k++)
        F_now[k] = V[s->o_fbeam + k];
    if (s->last_m != 1) /* a step of another length before: the extrapolation starts anew */
        s->has_prev = 0;
    if (s->has_prev)
        for (int k = 0; k < NF; k++)
            s->f[k] = 1.5 * F_now[k] + -0.5 * s->F_prev[k];
    else
        for (int k = 0; k < NF; k++)
            s->f[k] = 1.0 * F_now[k];
    long rc = s->advance_span(V, 1, 0.0, s->msg, (long)s->msg_len);
    if (rc) {
        s->rc = rc;
        return PAIR_FAIL_STEP;
    }
    s->joint_n += 1;
    if (s->joint_step(s->plan, s->joint_n % s->flush_every ? 0.0 : s->tiny))
        return PAIR_EKERNEL;
    for (int k = 0; k < NF; k++)
        s->F_prev[k] = F_now[k];
    s->has_prev = 1;
    s->last_m = 1;
    s->n += 1;
    s->steps += 1;
    s->observed = 0;
    return PAIR_DONE;
}

/* Advance the pair from its current point, recording up to max_rows rows (ROW doubles each) into
 * rows, and as many of s->n_weld weld rows into weld; see the file's head for what ends a call.
 * s->rows: rows recorded by this call. */
EXPORT long pair_loop_run(PairLoop *s, double *rows, double *weld, long max_rows)
{
    s->rows = 0;
    if (max_rows < 1 || s->flush_every < 1 || s->n_out < 2 * NF + N_CB || (s->n_weld > 0 && !weld))
        return PAIR_EARG;
    for (;;) {
        if (!s->observed) {
            double *row = rows + ROW * s->rows;
            long rc = observe(s, row, s->n_weld > 0 ? weld + s->n_weld * s->rows : NULL);
            if (rc)
                return rc;
            s->rows += 1;
            s->observed = 1;
            if (s->n >= s->n_total)
                return PAIR_DONE;
            if (far_rule(s, row) > 1)
                return PAIR_FAR;
            if (s->rows >= max_rows)
                return PAIR_CHUNK;
        }
        long rc = step(s);
        if (rc)
            return rc;
    }
}

/* ---------------------------------------------------------------------------------------------------
 * The co-simulation's time loop (master/engines/fmi_loop.py runs it): two FMUs coupled as
 * master/coupling/crossing.py simulate couples them with the Jacobi algorithm, many communication
 * steps per call, through the FMUs' own C functions (fmi2GetReal, fmi2SetReal, fmi2DoStep or their
 * FMI 3.0 twins, the pointers fmpy loaded, on the instances fmpy made).  Per point t_n = n h, as
 * algorithms.Coupling.observe and observers.Recording: the joint's outputs got, its beam values set as
 * the vehicle's inputs, the vehicle's outputs got (and the joint's weld stresses, when recorded), the
 * row recorded (t, then the vehicle's output buffer, the joint's, the stresses); the far-step rule;
 * then algorithms.Jacobi.step: the held force (Algorithm.held_force, extrapolation 0, 1 or 2, its
 * history restarted after a step of another length) set as the joint's input, the vehicle's doStep,
 * the joint's.  Any call answering more than fmi2Warning ends the call (FMI_FAIL: which FMU, which call,
 * its status, t and h in the struct). */

enum { FMI_DONE = 0, FMI_CHUNK = 2, FMI_FAIL = 3, FMI_EARG = -1 };
enum { CALL_GET = 0, CALL_SET = 1, CALL_STEP = 2 };
#define FMI_LAYOUT_VERSION 1

typedef int (*fmi2_get_fn)(void *c, const uint32_t *vr, size_t nvr, double *v);
typedef int (*fmi2_set_fn)(void *c, const uint32_t *vr, size_t nvr, const double *v);
typedef int (*fmi2_step_fn)(void *c, double t, double h, int no_set_prior);
typedef int (*fmi3_get_fn)(void *c, const uint32_t *vr, size_t nvr, double *v, size_t nv);
typedef int (*fmi3_set_fn)(void *c, const uint32_t *vr, size_t nvr, const double *v, size_t nv);
typedef int (*fmi3_step_fn)(void *c, double t, double h, _Bool no_set_prior, _Bool *event, _Bool *terminate,
                            _Bool *early, double *last);

/* one FMU: its instance, FMI version (2 or 3) and the three functions */
typedef struct {
    void *comp;
    void *get, *set, *do_step;
    int64_t version;
} FmiSide;

/* the variables of one get or set call: value references (fmi2ValueReference, fmi3ValueReference: both
 * uint32) and the buffer of their values */
typedef struct {
    const uint32_t *vr;
    int64_t n;
    double *v;
} FmiBuf;

typedef struct {
    FmiSide vehicle, joint;
    FmiBuf joint_out, vehicle_in, vehicle_out, joint_in, sigma; /* sigma.n 0: not recorded */
    const int64_t *beam_src; /* per vehicle input, its joint output's index */
    int64_t o_fbeam, o_ftire, o_zf, o_zr; /* F_beam (NF), F_tire (4), z_front, z_rear in the vehicle's outputs */
    int64_t o_ymon;                       /* y_mon (N_CB) in the joint's outputs */
    int64_t n_sigma;                      /* the stresses a row records (the first of sigma) */
    double sigma_limit;                   /* FarSteps.stresses_quiet: |sigma| <= it; < 0: no test */
    int64_t extrapolation;                /* 0, 1, 2 */
    double h;
    int64_t n_total;
    FarRule rule;
    /* carried from call to call */
    int64_t n, last_m, n_hist, observed, steps;
    double y_peak, loud_until;
    double F_hist[2 * NF]; /* the forces of the last points, newest first (n_hist of them) */
    /* out */
    int64_t rows;
    int64_t fail_side, fail_call, fail_status; /* 0 vehicle, 1 joint; CALL_*; the status */
    double fail_t, fail_h;
} FmiLoop;

#define FFIELD(name) {#name, (int)offsetof(FmiLoop, name)}
#define FRULE(name) {#name, (int)offsetof(FmiLoop, rule.name)}

static const Field FMI_FIELDS[] = {
    FFIELD(vehicle), FFIELD(joint), FFIELD(joint_out), FFIELD(vehicle_in), FFIELD(vehicle_out), FFIELD(joint_in),
    FFIELD(sigma), FFIELD(beam_src), FFIELD(o_fbeam), FFIELD(o_ftire), FFIELD(o_zf), FFIELD(o_zr), FFIELD(o_ymon),
    FFIELD(n_sigma), FFIELD(sigma_limit), FFIELD(extrapolation), FFIELD(h), FFIELD(n_total), FRULE(far),
    FRULE(tire_peaks), FRULE(reach), FRULE(speed), FRULE(W), FRULE(y_tol), FRULE(window), FRULE(F_static),
    FRULE(F_tol), FRULE(tire_lo), FRULE(tire_hi), FFIELD(n), FFIELD(last_m), FFIELD(n_hist), FFIELD(observed),
    FFIELD(steps), FFIELD(y_peak), FFIELD(loud_until), FFIELD(F_hist), FFIELD(rows), FFIELD(fail_side),
    FFIELD(fail_call), FFIELD(fail_status), FFIELD(fail_t), FFIELD(fail_h),
};

/* version, struct size, NF, then every field's byte offset in order (master/engines/fmi_loop.py checks it) */
EXPORT const char *fmi_loop_layout(void)
{
    static char text[2048];
    int k = snprintf(text, sizeof text, "version=%d size=%d nf=%d", FMI_LAYOUT_VERSION, (int)sizeof(FmiLoop), NF);
    return with_fields(text, sizeof text, k, FMI_FIELDS, sizeof FMI_FIELDS / sizeof FMI_FIELDS[0]);
}

static int fmi_get(const FmiSide *f, const FmiBuf *b)
{
    if (f->version == 3)
        return ((fmi3_get_fn)f->get)(f->comp, b->vr, (size_t)b->n, b->v, (size_t)b->n);
    return ((fmi2_get_fn)f->get)(f->comp, b->vr, (size_t)b->n, b->v);
}

static int fmi_set(const FmiSide *f, const FmiBuf *b)
{
    if (f->version == 3)
        return ((fmi3_set_fn)f->set)(f->comp, b->vr, (size_t)b->n, b->v, (size_t)b->n);
    return ((fmi2_set_fn)f->set)(f->comp, b->vr, (size_t)b->n, b->v);
}

static int fmi_step(const FmiSide *f, double t, double h)
{
    if (f->version == 3) {
        _Bool event = 0, terminate = 0, early = 0;
        double last = 0.0;
        return ((fmi3_step_fn)f->do_step)(f->comp, t, h, 1, &event, &terminate, &early, &last);
    }
    return ((fmi2_step_fn)f->do_step)(f->comp, t, h, 1);
}

/* a call's status: 0 if fine (ok, warning), else FMI_FAIL with what failed noted */
static long fmi_check(FmiLoop *s, int status, int64_t side, int64_t call, double t, double h)
{
    if (status <= 1)
        return 0;
    s->fail_side = side;
    s->fail_call = call;
    s->fail_status = status;
    s->fail_t = t;
    s->fail_h = h;
    return FMI_FAIL;
}

/* the exchange at the current point and its row */
static long fmi_observe(FmiLoop *s, double *row)
{
    double t = (double)s->n * s->h;
    long rc;
    if ((rc = fmi_check(s, fmi_get(&s->joint, &s->joint_out), 1, CALL_GET, t, 0.0)))
        return rc;
    for (int64_t k = 0; k < s->vehicle_in.n; k++)
        s->vehicle_in.v[k] = s->joint_out.v[s->beam_src[k]];
    if ((rc = fmi_check(s, fmi_set(&s->vehicle, &s->vehicle_in), 0, CALL_SET, t, 0.0)))
        return rc;
    if ((rc = fmi_check(s, fmi_get(&s->vehicle, &s->vehicle_out), 0, CALL_GET, t, 0.0)))
        return rc;
    if (s->sigma.n > 0 && (rc = fmi_check(s, fmi_get(&s->joint, &s->sigma), 1, CALL_GET, t, 0.0)))
        return rc;
    double *r = row;
    *r++ = t;
    for (int64_t k = 0; k < s->vehicle_out.n; k++)
        *r++ = s->vehicle_out.v[k];
    for (int64_t k = 0; k < s->joint_out.n; k++)
        *r++ = s->joint_out.v[k];
    for (int64_t k = 0; k < s->n_sigma; k++)
        *r++ = s->sigma.v[k];
    return 0;
}

/* crossing.FarSteps at the current point: the steps of the next step */
static int64_t fmi_far_rule(FmiLoop *s)
{
    const double *vo = s->vehicle_out.v;
    int64_t m = far_rule_at(&s->rule, &s->y_peak, &s->loud_until, s->n, s->n_total, s->h, (double)s->n * s->h,
                            s->joint_out.v + s->o_ymon, vo + s->o_ftire, vo[s->o_zf], vo[s->o_zr]);
    if (m > 1 && s->sigma_limit >= 0.0) /* FarSteps.stresses_quiet, on this point's stresses */
        for (int64_t k = 0; k < s->n_sigma; k++)
            if (!(fabs(s->sigma.v[k]) <= s->sigma_limit))
                return 1;
    return m;
}

/* Jacobi.step over m base steps */
static long fmi_step_pair(FmiLoop *s, int64_t m)
{
    static const double W[3][3] = {{1.0, 0.0, 0.0}, {1.5, -0.5, 0.0}, {23.0 / 12, -16.0 / 12, 5.0 / 12}};
    double t = (double)s->n * s->h, hm = (double)m * s->h, F_now[NF];
    const double *fb = s->vehicle_out.v + s->o_fbeam;
    for (int k = 0; k < NF; k++)
        F_now[k] = fb[k];
    if (m != s->last_m) /* equal_steps False: the history restarts */
        s->n_hist = 0;
    int64_t order = s->extrapolation < s->n_hist ? s->extrapolation : s->n_hist;
    const double *w = W[order];
    for (int k = 0; k < NF; k++) { /* held_force: w0 F_now, then + w_j F_{n-j}, in order */
        double out = w[0] * F_now[k];
        for (int64_t j = 1; j <= order; j++)
            out = out + w[j] * s->F_hist[(j - 1) * NF + k];
        s->joint_in.v[k] = out;
    }
    long rc;
    if ((rc = fmi_check(s, fmi_set(&s->joint, &s->joint_in), 1, CALL_SET, t, hm)))
        return rc;
    if ((rc = fmi_check(s, fmi_step(&s->vehicle, t, hm), 0, CALL_STEP, t, hm)))
        return rc;
    if ((rc = fmi_check(s, fmi_step(&s->joint, t, hm), 1, CALL_STEP, t, hm)))
        return rc;
    int64_t keep = s->extrapolation > 1 ? s->extrapolation : 1; /* the history keeps max(order, 1) */
    for (int64_t j = keep - 1; j > 0; j--)
        for (int k = 0; k < NF; k++)
            s->F_hist[j * NF + k] = s->F_hist[(j - 1) * NF + k];
    for (int k = 0; k < NF; k++)
        s->F_hist[k] = F_now[k];
    s->n_hist = s->n_hist + 1 < keep ? s->n_hist + 1 : keep;
    s->last_m = m;
    s->n += m;
    s->steps += 1;
    s->observed = 0;
    return 0;
}

/* Advance the two FMUs from the current point, recording up to max_rows rows (1 + vehicle_out.n +
 * joint_out.n + n_sigma doubles each); returns FMI_DONE after the last point, FMI_CHUNK after max_rows
 * (the last one recorded, its step not taken), FMI_FAIL (see above).  s->rows: rows recorded. */
EXPORT long fmi_loop_run(FmiLoop *s, double *rows, long max_rows)
{
    s->rows = 0;
    if (max_rows < 1 || s->joint_in.n != NF || s->extrapolation < 0 || s->extrapolation > 2 || s->n_sigma > s->sigma.n)
        return FMI_EARG;
    int64_t width = 1 + s->vehicle_out.n + s->joint_out.n + s->n_sigma;
    for (;;) {
        if (!s->observed) {
            long rc = fmi_observe(s, rows + width * s->rows);
            if (rc)
                return rc;
            s->rows += 1;
            s->observed = 1;
            if (s->n >= s->n_total)
                return FMI_DONE;
            if (s->rows >= max_rows)
                return FMI_CHUNK;
        }
        long rc = fmi_step_pair(s, fmi_far_rule(s));
        if (rc)
            return rc;
    }
}
