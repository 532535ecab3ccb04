/* Native hot path of the closed loop: the eq. (3) force injection (an mjcb_control callback), the PNDSC/NDSC
 * containment law (eqs. 58-65) and a loop that runs many control steps per call from Python.
 *
 * Every function here is a transcription of a numpy reference, operation for operation and in the same order:
 *   auv_forces      <- auv_mujoco.plant.fleet.Plant.reference_forces (and auv_mujoco.plant.hydrodynamics.nu_dot)
 *   auv_thrusters_step <- auv_mujoco.plant.thrusters.ThrusterBank.step (auv_mujoco.plant.allocation.allocate)
 *   auv_ctrl_step   <- controllers.dsc.NeuralDSC.step with controllers.pndsc / controllers.ndsc._adapt
 *   auv_loop_*      <- auv_mujoco.loop.closed_loop.ClosedLoop.step (leaders, measurement, law, record, plant step)
 *   auv_channel_*   <- auv_mujoco.world.channel.Channel.process (broadcasts, losses, latencies, arrivals)
 * Sums run one term after another, in the order the reference states (controllers.planar.edge_sum over the
 * neighbours, controllers.sums over inputs and features); the build disables floating-point contraction
 * (-ffp-contract=off); and the transcendental functions are numpy's own float64 inner loops when
 * auv_mujoco.native could validate them (libm otherwise). The result is the reference's, bit for bit, when those loops are used.
 *
 * The structs are declared once, in auv_native.h, which cffi also reads (auv_mujoco/native/_build.py); the Python
 * side (auv_mujoco/native/bindings.py) owns every buffer and fills the structs by field name.
 *
 * This file is compiled by the build backend at install time into the extension auv_mujoco.native._core. It is not
 * linked against libmujoco: it uses MuJoCo's headers for mjData's layout, and calls mj_step and sets mjcb_control
 * through the pointers the loader passes in (auv_loop.mj_step, auv_loop.mjcb_control), taken from the very
 * libmujoco the Python bindings loaded. The loader checks mjVERSION_HEADER against mujoco.mj_version().
 */

#include <limits.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "auv_native.h"

const double auv_step_tol = AUV_STEP_TOL;

#ifndef AUV_SOURCE_SHA256
#define AUV_SOURCE_SHA256 "unknown"
#endif

int auv_mujoco_header_version(void) { return mjVERSION_HEADER; }

const char *auv_source_sha256(void) { return AUV_SOURCE_SHA256; }

/* ------------------------------------------------------------------------------------------- helpers */

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* y[i] = f(x[i]) over a contiguous run of n doubles */
static void vapply(const auv_func *f, double (*libm)(double), const double *x, double *y, ptrdiff_t n) {
  if (n <= 0) return;
  if (f->fn) {
    char *args[2] = {(char *)x, (char *)y};
    ptrdiff_t dims[1] = {n};
    ptrdiff_t steps[2] = {sizeof(double), sizeof(double)};
    f->fn(args, dims, steps, f->data);
  } else {
    for (ptrdiff_t i = 0; i < n; i++) y[i] = libm(x[i]);
  }
}

void auv_apply(const auv_math *mf, int which, const double *x, double *y, long long n) {
  switch (which) {
    case 0: vapply(&mf->sin, sin, x, y, n); break;
    case 1: vapply(&mf->cos, cos, x, y, n); break;
    case 2: vapply(&mf->tanh, tanh, x, y, n); break;
    case 3: vapply(&mf->exp, exp, x, y, n); break;
    default: break;
  }
}

/* ((0.0 + a[0]) + a[1]) + ...: controllers.sums.sum_from_zero, whose order is part of its definition */
static double sum_from_zero(const double *a, ptrdiff_t n) {
  double acc = 0.0;
  for (ptrdiff_t i = 0; i < n; i++) acc += a[i];
  return acc;
}

/* wrap_angle of frames.py / controllers/dsc.py: np.mod(a + pi, 2 pi) - pi, with -pi mapped to pi.
 * np.mod of float64 is numpy's npy_divmod remainder: fmod, moved to the sign of the divisor. */
static double wrap_angle(double a) {
  const double two_pi = 2.0 * M_PI;
  double x = a + M_PI;
  double mod = fmod(x, two_pi);
  if (mod != 0.0) {
    if ((two_pi < 0) != (mod < 0)) mod += two_pi;
  } else {
    mod = copysign(0.0, two_pi);
  }
  double w = mod - M_PI;
  return (w == -M_PI) ? M_PI : w;
}

void auv_wrap(const double *x, double *y, long long n) {
  for (long long i = 0; i < n; i++) y[i] = wrap_angle(x[i]);
}

/* ------------------------------------------------------------------------------------------- plant */

/* h(nu) of hydrodynamics.hydro_force for vehicle i, then nu_dot = (tau - tau_w - h) / M (eq. 3).
 * nuc: the current in the body frame, or NULL without current. */
static void nu_dot_i(const auv_plant *p, int i, const double nu[3], const double *nuc, const double tau[3],
                     const double tau_w[3], double out[3]) {
  const double *dl = p->d_lin + 3 * i, *dq = p->d_quad + 3 * i;
  double h[3];
  if (!nuc) {
    const double *ms = p->mass + 3 * i;
    double u = nu[0], v = nu[1], r = nu[2];
    double c0 = -ms[1] * v * r, c1 = ms[0] * u * r, c2 = (ms[1] - ms[0]) * u * v;
    h[0] = c0 + (dl[0] + dq[0] * fabs(u)) * u;
    h[1] = c1 + (dl[1] + dq[1] * fabs(v)) * v;
    h[2] = c2 + (dl[2] + dq[2] * fabs(r)) * r;
  } else {
    const double *rb = p->rigid + 3 * i, *ad = p->added + 3 * i;
    double u = nu[0], v = nu[1], r = nu[2];
    double ur = u - nuc[0], vr = v - nuc[1], rr = r - nuc[2];
    double crb[3] = {-rb[1] * v * r, rb[0] * u * r, (rb[1] - rb[0]) * u * v};
    double ca[3] = {-ad[1] * vr * rr, ad[0] * ur * rr, (ad[1] - ad[0]) * ur * vr};
    double dm[3] = {(dl[0] + dq[0] * fabs(ur)) * ur, (dl[1] + dq[1] * fabs(vr)) * vr,
                    (dl[2] + dq[2] * fabs(rr)) * rr};
    double ms[3] = {-ad[0] * r * nuc[1], ad[1] * r * nuc[0], 0.0};
    for (int a = 0; a < 3; a++) h[a] = ((crb[a] + ca[a]) + dm[a]) + ms[a];
  }
  const double *mm = p->mass + 3 * i;
  for (int a = 0; a < 3; a++) out[a] = ((tau[a] - tau_w[a]) - h[a]) / mm[a];
}

/* nu_c = R(psi)^T V_c (frames.world_to_body) */
static void current_body(const double *V, double c, double s, double out[3]) {
  out[0] = c * V[0] + s * V[1];
  out[1] = -s * V[0] + c * V[1];
  out[2] = V[2];
}

/* The spatial current fields: auv_mujoco.world.current_fields.vortex_world and shear_field, the same operations
 * in the same order, with numpy's exp and tanh (auv_math), so the two agree bit for bit. */
void auv_field_eval(const auv_math *math, int kind, const double *p, const double *x, const double *y, double t,
                    int n, double *scratch, double *out) {
  double *a = scratch, *b = scratch + n;
  if (kind == AUV_FIELD_VORTEX) {
    const double cx = p[0] + p[2] * t, cy = p[1] + p[3] * t;
    for (int i = 0; i < n; i++) {
      double dx = x[i] - cx, dy = y[i] - cy;
      a[i] = -((dx * dx + dy * dy) / p[5]);
    }
    vapply(&math->exp, exp, a, b, n);
    for (int i = 0; i < n; i++) {
      double dx = x[i] - cx, dy = y[i] - cy;
      double q = -a[i];
      double g = q >= 1e-3 ? (1.0 - b[i]) / q : 1.0 - q * (0.5 - q * (1.0 / 6.0 - q / 24.0));
      double w = p[4] * g;
      out[3 * i] = p[2] - w * dy;
      out[3 * i + 1] = p[3] + w * dx;
      out[3 * i + 2] = 0.0;
    }
  } else if (kind == AUV_FIELD_SHEAR) {
    for (int i = 0; i < n; i++) a[i] = ((x[i] - p[0]) * p[2] + (y[i] - p[1]) * p[3]) / p[4];
    vapply(&math->tanh, tanh, a, b, n);
    for (int i = 0; i < n; i++) {
      double u = p[5] * b[i];
      out[3 * i] = u * p[6];
      out[3 * i + 1] = u * p[7];
      out[3 * i + 2] = 0.0;
    }
  }
}

/* numpy.searchsorted(a, v, side="right"): the number of a's n increasing values <= v. */
static int count_at_most(const double *a, int n, double v) {
  int lo = 0, hi = n;
  while (lo < hi) {
    int mid = lo + (hi - lo) / 2;
    if (a[mid] <= v)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo;
}

static int clip_int(int v, int lo, int hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* One time slice's bilinear interpolation at cell (ix, iy) of the window (ny_w cells per row), in the order of
 * GridField.velocity_world: (((1 - fx)(1 - fy) s00 + fx (1 - fy) s10) + (1 - fx) fy s01) + fx fy s11. */
static double bilinear(const double *s, int ny_w, int ix, int iy, double fx, double fy) {
  const double *r0 = s + (ptrdiff_t)ix * ny_w + iy, *r1 = r0 + ny_w;
  return (1.0 - fx) * (1.0 - fy) * r0[0] + fx * (1.0 - fy) * r1[0] + (1.0 - fx) * fy * r0[1] + fx * fy * r1[1];
}

/* auv_mujoco.world.current_grid.GridField.velocity_world: the same steps in the same order (time index and
 * weight, clip to the grid, cell and fractions, the two slices' bilinear values weighted 1 - a and a, the second
 * skipped when a == 0, then zeros for masked cells and, under "zero", for vehicles outside). */
int auv_grid_eval(const auv_grid *g, const double *x, const double *y, double t, int n, double *out) {
  const double *ts = g->t_s, *gx = g->x_m, *gy = g->y_m;
  const int nx = g->nx, ny = g->ny;
  int i = 0;
  double a = 0.0;
  for (int v = 0; v < 3 * n; v++) out[v] = 0.0;
  if (g->n_t > 1) {
    if (!(ts[0] <= t && t <= ts[g->n_t - 1])) {
      if (g->policy == 0) return 1;
      if (g->policy == 2) return 0;
      t = fmin(fmax(t, ts[0]), ts[g->n_t - 1]);
    }
    i = count_at_most(ts, g->n_t, t) - 1;
    if (i > g->n_t - 2) i = g->n_t - 2;
    a = (t - ts[i]) / (ts[i + 1] - ts[i]);
  }
  /* the window must hold slices i and i + 1 (i alone for a file of one time) */
  const int last = i + 1 < g->n_t ? i + 1 : i;
  if (g->ns <= 0 || i < g->w0 || last >= g->w0 + g->ns) return 1;
  const int j = i - g->w0, j1 = j + 1 < g->ns ? j + 1 : g->ns - 1;
  const int nyw = g->y1 - g->y0 + 1;
  const ptrdiff_t slice = (ptrdiff_t)(g->x1 - g->x0 + 1) * nyw;
  for (int v = 0; v < n; v++) {
    const int outside = x[v] < gx[0] || x[v] > gx[nx - 1] || y[v] < gy[0] || y[v] > gy[ny - 1];
    if (outside && g->policy == 0) return 1;
    const double xc = fmin(fmax(x[v], gx[0]), gx[nx - 1]), yc = fmin(fmax(y[v], gy[0]), gy[ny - 1]);
    const int ix = clip_int(count_at_most(gx, nx, xc) - 1, 0, nx - 2);
    const int iy = clip_int(count_at_most(gy, ny, yc) - 1, 0, ny - 2);
    if (ix < g->x0 || ix + 1 > g->x1 || iy < g->y0 || iy + 1 > g->y1) return 1;
    const double fx = (xc - gx[ix]) / (gx[ix + 1] - gx[ix]);
    const double fy = (yc - gy[iy]) / (gy[iy + 1] - gy[iy]);
    const int cx = ix - g->x0, cy = iy - g->y0;
    for (int c = 0; c < 2; c++) {
      const double *data = c == 0 ? g->wu : g->wv;
      double val = 0.0;
      val += (1.0 - a) * bilinear(data + j * slice, nyw, cx, cy, fx, fy);
      if (a != 0.0) val += a * bilinear(data + j1 * slice, nyw, cx, cy, fx, fy);
      out[3 * v + c] = val;
    }
    const int bad = !(isfinite(out[3 * v]) && isfinite(out[3 * v + 1]));
    if (bad && g->policy == 0) return 1;
    if (bad || (outside && g->policy == 2)) out[3 * v] = out[3 * v + 1] = 0.0;
  }
  return 0;
}

static _Thread_local auv_plant *active_plant = NULL;

/* Make p the plant the callback serves in this thread (NULL: none). Returns the previous one. */
auv_plant *auv_set_plant(auv_plant *p) {
  auv_plant *old = active_plant;
  active_plant = p;
  return old;
}

/* mjcb_control: the exact eq. (3) wrench at the stage state, into xfrc_applied (RK4 calls it 4 times a step). */
void auv_forces(const mjModel *m, mjData *d) {
  (void)m;
  auv_plant *p = active_plant;
  if (!p || p->d != d) return;
  double t0 = p->profile ? now_s() : 0.0;
  int n = p->n;
  double *psi = p->scratch, *cs = p->scratch + n, *sn = p->scratch + 2 * n;
  for (int i = 0; i < n; i++) psi[i] = d->qpos[p->qadr[3 * i + 2]];
  vapply(&p->math->cos, cos, psi, cs, n);
  vapply(&p->math->sin, sin, psi, sn, n);
  for (int i = 0; i < n; i++) {
    const int *da = p->dadr + 3 * i;
    double c = cs[i], s = sn[i];
    double xd = d->qvel[da[0]], yd = d->qvel[da[1]], r = d->qvel[da[2]];
    double nu[3] = {c * xd + s * yd, -s * xd + c * yd, r};
    double nuc[3], acc[3];
    if (p->has_current) current_body(p->has_current == 2 ? p->current_each + 3 * i : p->current, c, s, nuc);
    nu_dot_i(p, i, nu, p->has_current ? nuc : NULL, p->tau + 3 * i, p->tau_w + 3 * i, acc);
    acc[0] -= nu[2] * nu[1]; /* + S(r) nu */
    acc[1] += nu[2] * nu[0];
    const double *mj = p->mj_mass + 3 * i;
    double *xf = d->xfrc_applied + 6 * p->body[i]; /* world-frame force at the CoM, torque about z */
    double f0 = (c * acc[0] - s * acc[1]) * mj[0], f1 = (s * acc[0] + c * acc[1]) * mj[1], f5 = acc[2] * mj[2];
    if (isfinite(f0) && isfinite(f1) && isfinite(f5)) {
      xf[0] = f0;
      xf[1] = f1;
      xf[5] = f5;
    } else { /* MuJoCo maps xfrc_applied through J^T over every dof (0 * NaN = NaN): keep a diverging vehicle's
              * non-finite force on its own dofs, so the divergence is reported for the vehicle it belongs to */
      xf[0] = xf[1] = xf[5] = 0.0;
      d->qfrc_applied[da[0]] = f0;
      d->qfrc_applied[da[1]] = f1;
      d->qfrc_applied[da[2]] = f5;
    }
  }
  p->n_calls++;
  if (p->profile) p->forces_s += now_s() - t0;
}

/* ------------------------------------------------------------------------------------------- thrusters */

/* propeller command n of thrust t within [lo, hi] (ThrusterBank's _inverse_map) */
static double thr_inverse(double t, double lo, double hi) {
  if (t > 0.0) return sqrt(t / hi);
  if (t < 0.0) return -sqrt(t / lo);
  return 0.0;
}

/* thrust of propeller command s (_forward_map) */
static double thr_forward(double s, double lo, double hi) { return s >= 0.0 ? hi * (s * s) : lo * (s * s); }

/* One control step of every vehicle's thrusters: allocation (allocation.allocate, the redistributed weighted
 * pseudo-inverse), the exact ZOH lag, rate limit and bounds (ThrusterBank._advance), and the achieved force
 * (allocation.body_force; the command itself for a vehicle without thrusters). */
void auv_thrusters_step(auv_thrusters *t, const double *tau_cmd) {
  const int n = t->n_max;
  const long long nsub = 1LL << n;
  for (int i = 0; i < t->m; i++) {
    const double *B = t->B + (ptrdiff_t)3 * n * i, *lo = t->lo + n * i, *hi = t->hi + n * i;
    const double *tc = tau_cmd + 3 * i;
    double *T = t->t_cmd + n * i, *sat = t->saturated + n * i;
    long long free_mask = (1LL << t->count[i]) - 1;
    double r[3] = {tc[0], tc[1], tc[2]};
    for (int j = 0; j < n; j++) {
      T[j] = 0.0;
      sat[j] = 0.0;
    }
    for (int it = 0; it < n; it++) {
      const double *Ps = t->P + ((ptrdiff_t)i * nsub + free_mask) * n * 3;
      long long newly = 0;
      for (int j = 0; j < n; j++) {
        if (!(free_mask >> j & 1)) continue;
        const double *pj = Ps + 3 * j;
        double v = (pj[0] * r[0] + pj[1] * r[1]) + pj[2] * r[2];
        int over = v > hi[j], under = v < lo[j];
        T[j] = over ? hi[j] : (under ? lo[j] : v);
        if (over || under) {
          sat[j] = 1.0;
          newly |= 1LL << j;
        }
      }
      if (!newly) break;
      free_mask &= ~newly;
      for (int a = 0; a < 3; a++) r[a] = tc[a];
      for (int j = 0; j < n; j++) {
        if (free_mask >> j & 1) continue;
        for (int a = 0; a < 3; a++) r[a] = r[a] - B[n * a + j] * T[j];
      }
      if (!free_mask) break;
    }
    double *st = t->state + n * i, *th = t->thrust + n * i;
    const double *lag = t->lag + n * i, *dmax = t->max_step + n * i;
    const int *quad = t->quadratic + n * i;
    for (int j = 0; j < n; j++) {
      double s_old = st[j], t_old = th[j];
      double s_cmd = quad[j] ? thr_inverse(T[j], lo[j], hi[j]) : T[j];
      double s_new = s_old + lag[j] * (s_cmd - s_old);
      double t_new = quad[j] ? thr_forward(s_new, lo[j], hi[j]) : s_new;
      double t_lim = t_new > t_old + dmax[j] ? t_old + dmax[j] : (t_new < t_old - dmax[j] ? t_old - dmax[j] : t_new);
      t_lim = t_lim > hi[j] ? hi[j] : (t_lim < lo[j] ? lo[j] : t_lim);
      if (t_lim != t_new) s_new = quad[j] ? thr_inverse(t_lim, lo[j], hi[j]) : t_lim;
      st[j] = s_new;
      th[j] = t_lim;
    }
    double *out = t->tau + 3 * i;
    if (t->count[i] == 0) {
      for (int a = 0; a < 3; a++) out[a] = tc[a];
    } else {
      double acc[3] = {0.0, 0.0, 0.0};
      for (int j = 0; j < n; j++)
        for (int a = 0; a < 3; a++) acc[a] = acc[a] + B[n * a + j] * th[j];
      for (int a = 0; a < 3; a++) out[a] = acc[a];
    }
  }
}

/* ------------------------------------------------------------------------------------------- law */

long long auv_ctrl_scratch_len(int m, int n_leaders, int n_in, int n_hidden) {
  long long n_feat = n_hidden + 1;
  /* cos, sin (M); world rates (M + L, 3); xs (M, n_in); pre (M, s); What_dot and its square (s+1, 3) */
  return 2LL * m + 3LL * (m + n_leaders) + (long long)m * n_in + (long long)m * n_hidden + 6 * n_feat;
}

/* One control period of NeuralDSC.step: eta (M, 3) own poses (psi wrapped), nu (M, 3) own body velocities,
 * leaders' phi and phi_dot (L, 3). The followers' broadcasts are their own eta and nu (ClosedLoop.messages). */
void auv_ctrl_step(auv_ctrl *c, const double *eta, const double *nu, const double *lphi, const double *lphid) {
  const int M = c->m, L = c->n_leaders, NI = c->n_in, S = c->n_hidden, P = c->n_feat;
  double *cs = c->scratch, *sn = cs + M, *rates = sn + M, *xs = rates + 3 * (M + L), *pre = xs + M * NI,
         *wdot = pre + M * S, *sq = wdot + 3 * P;

  /* cos/sin of the own (wrapped) headings (the headings are gathered in `rates` before it is filled) */
  for (int i = 0; i < M; i++) rates[i] = eta[3 * i + 2];
  vapply(&c->math->cos, cos, rates, cs, M);
  vapply(&c->math->sin, sin, rates, sn, M);
  /* world-frame rates of every node: R(psi_j) nu_j for followers, phi_dot for leaders */
  for (int j = 0; j < M; j++) {
    const double *v = nu + 3 * j;
    rates[3 * j + 0] = cs[j] * v[0] - sn[j] * v[1];
    rates[3 * j + 1] = sn[j] * v[0] + cs[j] * v[1];
    rates[3 * j + 2] = v[2];
  }
  for (int l = 0; l < L; l++)
    for (int a = 0; a < 3; a++) rates[3 * (M + l) + a] = lphid[3 * l + a];

  const long long D1 = c->n_delay + 1;
  long long pos = *c->hist_pos;
  double *hist_now = c->nu_hist + pos * 3 * M;
  memcpy(hist_now, nu, sizeof(double) * 3 * M);
  const double *nu_delayed = c->nu_hist + ((pos + 1) % D1) * 3 * M;

  for (int i = 0; i < M; i++) {
    const double *ei = eta + 3 * i;
    double sz[3] = {0.0, 0.0, 0.0}, sr[3] = {0.0, 0.0, 0.0};
    for (int e = c->nb_ptr[i]; e < c->nb_ptr[i + 1]; e++) {
      int j = c->nb_idx[e];
      double a = c->nb_w[e];
      const double *node = j < M ? eta + 3 * j : lphi + 3 * (j - M);
      const double *rj = rates + 3 * j;
      double dr[3];
      if (c->edge_msg) { /* the message this receiver holds on edge e (controllers.dsc with Messages.held) */
        const double *h = c->edge_msg + AUV_MSG_SIZE * e;
        rj = h + AUV_MSG_ETA_DOT;
        node = h;
        if (c->dead_reckon) {
          double age = c->t_now - h[AUV_MSG_SENT];
          for (int q = 0; q < AUV_DOF; q++) dr[q] = h[AUV_MSG_ETA + q] + h[AUV_MSG_ETA_DOT + q] * age;
          node = dr;
        }
      }
      double d0 = ei[0] - node[0], d1 = ei[1] - node[1], d2 = wrap_angle(ei[2] - node[2]);
      sz[0] += a * d0;
      sz[1] += a * d1;
      sz[2] += a * d2;
      sr[0] += a * rj[0];
      sr[1] += a * rj[1];
      sr[2] += a * rj[2];
    }
    double ci = cs[i], si = sn[i];
    double z1[3] = {ci * sz[0] + si * sz[1], -si * sz[0] + ci * sz[1], sz[2]};   /* (58) */
    double feed[3] = {ci * sr[0] + si * sr[1], -si * sr[0] + ci * sr[1], sr[2]};
    for (int a = 0; a < 3; a++) {
      double alpha = (-c->k1[a] * z1[a] + feed[a]) / c->deg[i];                  /* (60') */
      double nu_d = c->nu_d_state[3 * i + a];
      c->z1[3 * i + a] = z1[a];
      c->alpha[3 * i + a] = alpha;
      c->nu_d[3 * i + a] = nu_d;
      c->nu_d_dot[3 * i + a] = (alpha - nu_d) / c->gamma_s;                     /* (61) */
      c->z2[3 * i + a] = nu[3 * i + a] - nu_d;                                   /* (62) */
    }
    /* xi = [1, nu, nu(t - t_d), tau(t - dt)], scaled */
    double *x = xs + NI * i;
    x[0] = 1.0 / c->in_scale[0];
    for (int a = 0; a < 3; a++) {
      x[1 + a] = nu[3 * i + a] / c->in_scale[1 + a];
      x[4 + a] = nu_delayed[3 * i + a] / c->in_scale[4 + a];
      x[7 + a] = c->tau_prev[3 * i + a] / c->in_scale[7 + a];
    }
  }

  /* hidden layer: pre-activations of all followers, then one elementwise call (as numpy does) */
  if (c->activation == 2) {
    double diff[64];
    const int nd = NI - 1;
    for (int i = 0; i < M; i++)
      for (int k = 0; k < S; k++) {
        const double *ck = c->centres + nd * k;
        for (int j = 0; j < nd; j++) {
          double t = xs[NI * i + 1 + j] - ck[j];
          diff[j] = t * t;
        }
        pre[S * i + k] = -sum_from_zero(diff, nd) / c->rbf_den;
      }
    vapply(&c->math->exp, exp, pre, pre, (ptrdiff_t)M * S);
    for (int i = 0; i < M; i++)
      for (int k = 0; k < S; k++) c->phi[P * i + 1 + k] = pre[S * i + k];
  } else {
    for (int i = 0; i < M; i++) {
      const double *x = xs + NI * i;
      for (int k = 0; k < S; k++) {
        double acc = x[0] * c->V[k];
        for (int j = 1; j < NI; j++) acc += x[j] * c->V[S * j + k];
        pre[S * i + k] = c->activation == 0 ? c->half_a * acc : acc;
      }
    }
    vapply(&c->math->tanh, tanh, pre, pre, (ptrdiff_t)M * S);
    for (int i = 0; i < M; i++)
      for (int k = 0; k < S; k++) {
        double t = pre[S * i + k];
        c->phi[P * i + 1 + k] = c->activation == 0 ? 0.5 * (1.0 + t) : t;
      }
  }

  const double dt = c->dt;
  for (int i = 0; i < M; i++) {
    double *ph = c->phi + P * i;
    double *W = c->W_hat + (ptrdiff_t)P * 3 * i;
    ph[0] = c->bias;
    double fh[3];
    for (int a = 0; a < 3; a++) {
      double acc = 0.0;
      for (int k = 0; k < P; k++) acc += ph[k] * W[3 * k + a];
      fh[a] = acc;                                                                  /* What^T phi */
    }
    double tau[3], nut[3], nhd[3];
    for (int a = 0; a < 3; a++) {
      tau[a] = (-c->k2[a] * c->z2[3 * i + a] + c->M_bar[3 * i + a] * c->nu_d_dot[3 * i + a]) + fh[a]; /* (63) */
      c->f_hat[3 * i + a] = fh[a];
      c->tau[3 * i + a] = tau[a];
      c->nu_hat[3 * i + a] = c->nu_hat_state[3 * i + a];
    }
    if (c->kind == 0) { /* PNDSC (64)-(65) */
      for (int a = 0; a < 3; a++) {
        nut[a] = c->nu_hat_state[3 * i + a] - nu[3 * i + a];
        nhd[a] = ((-fh[a] + tau[a]) - c->kappa_k2[a] * nut[a]) / c->M_bar[3 * i + a];
      }
      for (int k = 0; k < P; k++)
        for (int a = 0; a < 3; a++) wdot[3 * k + a] = c->Gamma * (ph[k] * nut[a] - c->k_W * W[3 * k + a]);
    } else { /* NDSC */
      const double *z2 = c->z2 + 3 * i;
      for (int k = 0; k < P; k++)
        for (int a = 0; a < 3; a++) wdot[3 * k + a] = -c->Gamma * (ph[k] * z2[a] + c->k_W * W[3 * k + a]);
    }
    /* ||What_dot||_F over the (s+1) x 3 block in row-major order */
    for (int q = 0; q < 3 * P; q++) sq[q] = wdot[q] * wdot[q];
    c->wdot_norm[i] = sqrt(sum_from_zero(sq, 3 * P));
    /* forward Euler */
    for (int a = 0; a < 3; a++) {
      c->nu_d_state[3 * i + a] = c->nu_d[3 * i + a] + dt * c->nu_d_dot[3 * i + a];
      if (c->kind == 0) c->nu_hat_state[3 * i + a] = c->nu_hat_state[3 * i + a] + dt * nhd[a];
      c->tau_prev[3 * i + a] = tau[a];
    }
    for (int q = 0; q < 3 * P; q++) W[q] = W[q] + dt * wdot[q];
  }
  *c->hist_pos = (pos + 1) % D1;
}

void auv_ar1(const double *a, double *z, double *out, long long T, long long S) {
  for (long long t = 0; t < T; t++) {
    double *y = out + t * S;
    for (long long s = 0; s < S; s++) {
      y[s] = y[s] + z[s]; /* numpy: add(y, z, y) */
      z[s] = y[s] * a[s]; /* numpy: multiply(y, a, z) */
    }
  }
}

/* ------------------------------------------------------------------------------------------- channel */

/* Channel.step_of: the first control step at or after t */
static long long step_of(double t, double dt) { return (long long)ceil(t / dt - AUV_STEP_TOL); }

/* Channel._next_broadcast: step of sender j's broadcast number tx_n[j] (n T + U(0, jitter)); -1: every step */
static long long next_broadcast(auv_channel *c, int j) {
  double period = c->period[j];
  if (period <= 0.0) return -1;
  double jit = 0.0;
  if (c->jitter[j] > 0) {
    jit = 0.0 + c->jitter[j] * c->ut[(long long)j * c->ut_width + c->ut_pos[j]];
    c->ut_pos[j] += 1;
  }
  return step_of((double)c->tx_n[j] * period + jit, c->dt);
}

static int due_at(const auv_channel *c, int j, long long k) { return c->next_tx[j] < 0 || c->next_tx[j] <= k; }

int auv_channel_ready(const auv_channel *c, long long k) {
  if (c->log_cap - c->log_n[0] < (long long)c->n_edges * (c->pend_cap + 1)) return 1;
  for (int j = 0; j < c->n_nodes; j++) {
    if (!due_at(c, j, k)) continue;
    if (c->next_tx[j] >= 0 && c->jitter[j] > 0 && c->ut_pos[j] + 1 > c->ut_width) return 1;
    for (int i = c->out_ptr[j]; i < c->out_ptr[j + 1]; i++) {
      int e = c->out_edges[i];
      if (c->u_pos[e] + c->draws[e] > c->u_width || c->pend_n[e] >= c->pend_cap) return 1;
    }
  }
  return 0;
}

/* Channel._quantised on one message (numpy's round is half to even: rint in the default rounding mode) */
static void quantise(const double *q, double *x) {
  static const int which[9] = {0, 0, 1, 2, 2, 3, 2, 2, 3}; /* position x y, angle, speed speed rate, speed speed rate */
  for (int a = 0; a < 9; a++) {
    double step = q[which[a]];
    if (step > 0) x[a] = rint(x[a] / step) * step;
  }
}

/* Channel._transmit on edge e: lost or not, and the latency in control steps */
static int transmit(auv_channel *c, int e, double dist, long long *steps) {
  const double *u = c->u + (long long)e * c->u_width + c->u_pos[e];
  c->u_pos[e] += c->draws[e];
  int col = 0, lost = 0;
  if (c->loss_kind[e] == 1) {
    lost = u[0] < c->p[e];
    col = 1;
  } else if (c->loss_kind[e] == 2) { /* move the chain, then lose with the state's probability */
    int bad = c->bad[e] ? !(u[0] < c->p_bg[e]) : (u[0] < c->p_gb[e]);
    c->bad[e] = (unsigned char)bad;
    lost = u[1] < (bad ? c->loss_bad[e] : c->loss_good[e]);
    col = 2;
  }
  double lat = 0.0;
  switch (c->lat_kind[e]) {
    case 1: lat = c->lat_value[e]; break;
    case 2: lat = c->lat_min[e] + (c->lat_max[e] - c->lat_min[e]) * u[col]; break;
    case 3: lat = dist / c->lat_c[e] + c->lat_proc[e]; break;
    default: break;
  }
  *steps = (long long)ceil(lat / c->dt - AUV_STEP_TOL);
  return lost;
}

/* Steps 2 and 3 of Channel.process at step k (the caller has checked auv_channel_ready; events and topology
 * switches are Python's). */
void auv_channel_step(auv_channel *c, long long k, const double *node) {
  const double t = (double)k * c->dt;
  const int cap = c->pend_cap;
  for (int j = 0; j < c->n_nodes; j++) { /* broadcasts */
    if (!due_at(c, j, k)) continue;
    if (c->next_tx[j] >= 0) {
      c->tx_n[j] += 1;
      c->next_tx[j] = next_broadcast(c, j);
    }
    if (!c->vehicle_up[j]) continue;
    const double *src = node + AUV_MSG_SIZE * j;
    for (int i = c->out_ptr[j]; i < c->out_ptr[j + 1]; i++) {
      int e = c->out_edges[i], r = c->receiver[e];
      if (!c->link_up[e] || !c->vehicle_up[r]) continue;
      double dist = hypot(src[0] - node[AUV_MSG_SIZE * r], src[1] - node[AUV_MSG_SIZE * r + 1]);
      if (!(dist <= c->max_range[e])) continue;
      c->sent[e] += 1;
      long long steps;
      if (transmit(c, e, dist, &steps)) continue;
      long long slot = c->pend_n[e]++;
      double *msg = c->pend_msg + ((long long)e * cap + slot) * AUV_MSG_SIZE;
      memcpy(msg, src, sizeof(double) * AUV_MSG_SENT);
      quantise(c->quant, msg);
      msg[AUV_MSG_SENT] = t;
      c->pend_step[(long long)e * cap + slot] = k + steps;
      if (k + steps < c->pend_min[e]) c->pend_min[e] = k + steps;
    }
  }
  for (int e = 0; e < c->n_edges; e++) { /* arrivals, each edge's in the order sent */
    if (c->pend_min[e] > k) continue;
    long long *st = c->pend_step + (long long)e * cap;
    double *msgs = c->pend_msg + (long long)e * cap * AUV_MSG_SIZE, *held = c->held + AUV_MSG_SIZE * (long long)e;
    long long w = 0, next = LLONG_MAX;
    for (long long s = 0; s < c->pend_n[e]; s++) {
      double *msg = msgs + AUV_MSG_SIZE * s;
      if (st[s] <= k) {
        if (!c->vehicle_up[c->receiver[e]]) continue; /* its receiver's modem is down: lost on arrival */
        c->delivered[e] += 1;
        if (msg[AUV_MSG_SENT] > held[AUV_MSG_SENT]) { /* an older message overtaken on the way is not kept */
          memcpy(held, msg, sizeof(double) * AUV_MSG_SIZE);
          if (c->inbox) memcpy(c->inbox[e], msg, sizeof(double) * AUV_MSG_SIZE);
          long long n = c->log_n[0]++;
          c->log_step[n] = k;
          c->log_edge[n] = e;
          c->log_sent[n] = msg[AUV_MSG_SENT];
        }
      } else {
        if (w != s) {
          st[w] = st[s];
          memcpy(msgs + AUV_MSG_SIZE * w, msg, sizeof(double) * AUV_MSG_SIZE);
        }
        if (st[w] < next) next = st[w];
        w++;
      }
    }
    c->pend_n[e] = w;
    c->pend_min[e] = next;
  }
}

/* ------------------------------------------------------------------------------------------- loop */

/* Pose the mocap leaders at phi (L, 3) (Plant.set_leaders). */
static void set_leaders(auv_loop *L, const double *phi) {
  int nl = L->n_leaders;
  if (nl == 0) return;
  double half[64], ch[64], sh[64];
  for (int b = 0; b < nl; b += 64) {
    int cnt = nl - b < 64 ? nl - b : 64;
    for (int l = 0; l < cnt; l++) half[l] = 0.5 * phi[3 * (b + l) + 2];
    vapply(&L->math->cos, cos, half, ch, cnt);
    vapply(&L->math->sin, sin, half, sh, cnt);
    for (int l = 0; l < cnt; l++) {
      int id = L->mocap[b + l];
      const double *p = phi + 3 * (b + l);
      L->d->mocap_pos[3 * id + 0] = p[0];
      L->d->mocap_pos[3 * id + 1] = p[1];
      L->d->mocap_pos[3 * id + 2] = 0.0;
      L->d->mocap_quat[4 * id + 0] = ch[l];
      L->d->mocap_quat[4 * id + 1] = 0.0 * half[l];
      L->d->mocap_quat[4 * id + 2] = 0.0 * half[l];
      L->d->mocap_quat[4 * id + 3] = sh[l];
    }
  }
}

/* Plant.state(): eta with psi wrapped, nu = R(psi)^T eta_dot with the unwrapped psi; keeps cos/sin of the
 * unwrapped psi in scratch for the recorded f. */
static void measure(auv_loop *L) {
  const auv_plant *p = L->plant;
  int n = L->n;
  double *psi = L->scratch, *cs = psi + n, *sn = cs + n;
  for (int i = 0; i < n; i++) psi[i] = L->d->qpos[p->qadr[3 * i + 2]];
  vapply(&L->math->cos, cos, psi, cs, n);
  vapply(&L->math->sin, sin, psi, sn, n);
  for (int i = 0; i < n; i++) {
    const int *qa = p->qadr + 3 * i, *da = p->dadr + 3 * i;
    double xd = L->d->qvel[da[0]], yd = L->d->qvel[da[1]];
    L->eta[3 * i + 0] = L->d->qpos[qa[0]];
    L->eta[3 * i + 1] = L->d->qpos[qa[1]];
    L->eta[3 * i + 2] = wrap_angle(psi[i]);
    L->nu[3 * i + 0] = cs[i] * xd + sn[i] * yd;
    L->nu[3 * i + 1] = -sn[i] * xd + cs[i] * yd;
    L->nu[3 * i + 2] = L->d->qvel[da[2]];
  }
}

static void fill_node(auv_loop *L, const double *phi, const double *phid, double t);

/* Leaders, measurement, the channel's step k when `channel` (broadcasts from this measurement, arrivals before
 * the law reads them) and the law at control step k: fills L->eta, L->nu, L->tau_law. */
static void control_step(auv_loop *L, long long k, int channel) {
  double t0 = now_s();
  const long long r = (k - L->k_base) * 3 * L->n_leaders; /* the row of step k in the leaders' window */
  const double *phi = L->phi_tab + r, *phid = L->phi_dot_tab + r;
  set_leaders(L, phi);
  measure(L);
  L->ctrl->t_now = L->t_tab[k - L->k_base];
  if (channel) {
    fill_node(L, phi, phid, L->ctrl->t_now);
    auv_channel_step(L->chan, k, L->node);
  }
  auv_ctrl_step(L->ctrl, L->eta, L->nu, phi, phid);
  memcpy(L->tau_law, L->ctrl->tau, sizeof(double) * 3 * L->n);
  L->t_control += now_s() - t0;
}

/* Leaders, measurement and the law at control step k, without the channel (Python runs it around this call). */
void auv_loop_control(auv_loop *L, long long k) { control_step(L, k, 0); }

/* What every node broadcasts at step k (auv_mujoco.loop.fanout.broadcasts, bit for bit) into L->node (N, 10),
 * from the measured followers (L->eta, L->nu) and the leaders' phi, phid at time t. */
static void fill_node(auv_loop *L, const double *phi, const double *phid, double t) {
  const int n = L->n, nl = L->n_leaders, nn = n + nl;
  double *node = L->node, *psi = L->node + AUV_MSG_SIZE * nn, *c = psi + nn, *sn = c + nn; /* node: (N, 10) + 3 N trig */
  for (int j = 0; j < nn; j++) psi[j] = j < n ? L->eta[3 * j + 2] : phi[3 * (j - n) + 2];
  vapply(&L->math->cos, cos, psi, c, nn);
  vapply(&L->math->sin, sin, psi, sn, nn);
  for (int j = 0; j < nn; j++) {
    double *o = node + AUV_MSG_SIZE * j;
    if (j < n) {
      const double *e = L->eta + 3 * j, *v = L->nu + 3 * j;
      double *pose = o + AUV_MSG_ETA, *rate = o + AUV_MSG_ETA_DOT, *body = o + AUV_MSG_NU;
      pose[0] = e[0]; pose[1] = e[1]; pose[2] = e[2];
      rate[0] = c[j] * v[0] - sn[j] * v[1];
      rate[1] = sn[j] * v[0] + c[j] * v[1];
      rate[2] = v[2];
      body[0] = v[0]; body[1] = v[1]; body[2] = v[2];
    } else {
      const double *e = phi + 3 * (j - n), *w = phid + 3 * (j - n);
      double *pose = o + AUV_MSG_ETA, *rate = o + AUV_MSG_ETA_DOT, *body = o + AUV_MSG_NU;
      pose[0] = e[0]; pose[1] = e[1]; pose[2] = e[2];
      rate[0] = w[0]; rate[1] = w[1]; rate[2] = w[2];
      body[0] = c[j] * w[0] + sn[j] * w[1];
      body[1] = -sn[j] * w[0] + c[j] * w[1];
      body[2] = w[2];
    }
    o[AUV_MSG_SENT] = t;
  }
}

/* Whether the loop runs the channel's step k here (not Python), and whether it can: 0 no, 1 yes, -1 not ready */
static int chan_here(const auv_loop *L, long long k) {
  if (!L->chan || k == L->chan_skip) return 0;
  return auv_channel_ready(L->chan, k) ? -1 : 1;
}

/* Leaders, measurement and every follower's own buffer and inbox at control step k (per-vehicle laws): the
 * arithmetic of auv_mujoco.loop.fanout.Fanout.update, bit for bit; with a channel, its step k writes the inboxes
 * of the messages kept. Returns 3 (nothing done) when the channel needs Python's service first. */
int auv_loop_measure(auv_loop *L, long long k) {
  int here = chan_here(L, k);
  if (here < 0) return L->status = 3;
  double t0 = now_s();
  const int n = L->n, nl = L->n_leaders;
  const long long r = (k - L->k_base) * 3 * nl;
  const double *phi = L->phi_tab + r, *phid = L->phi_dot_tab + r;
  const double t = L->t_tab[k - L->k_base];
  set_leaders(L, phi);
  measure(L);
  fill_node(L, phi, phid, t);
  if (here) auv_channel_step(L->chan, k, L->node);
  for (int i = 0; i < n; i++) {
    double *o = L->own_buf[i];
    for (int a = 0; a < AUV_DOF; a++) {
      o[AUV_OWN_ETA + a] = L->eta[AUV_DOF * i + a];
      o[AUV_OWN_NU + a] = L->nu[AUV_DOF * i + a];
      o[AUV_OWN_TAU + a] = L->plant->tau[AUV_DOF * i + a]; /* the force applied over the previous step */
    }
    o[AUV_OWN_T] = t;
  }
  for (int e = 0; e < L->n_edges; e++) memcpy(L->edge_buf[e], L->node + AUV_MSG_SIZE * L->edge_src[e], sizeof(double) * AUV_MSG_SIZE);
  L->t_control += now_s() - t0;
  return L->status = 0;
}

static int warning_counts(const mjData *d, int out[3]) {
  out[0] = d->warning[mjWARN_BADQACC].number;
  out[1] = d->warning[mjWARN_BADQVEL].number;
  out[2] = d->warning[mjWARN_BADQPOS].number;
  return 0;
}

/* Check, record and step control step k with the applied command tau (M, 3). Returns L->status. */
int auv_loop_finish(auv_loop *L, long long k, const double *tau) {
  const int n = L->n, nl = L->n_leaders;
  double t0 = now_s();
  L->status = 0;
  for (int i = 0; i < n; i++) {
    if (!(isfinite(tau[3 * i]) && isfinite(tau[3 * i + 1]) && isfinite(tau[3 * i + 2]))) {
      L->status = 1;
      L->bad = i;
      L->t_control += now_s() - t0;
      return 1;
    }
  }
  /* thrusters: from here on tau is the force they achieve over the step, tau_cmd the command (docs/thrusters.md) */
  const double *tau_cmd = tau;
  auv_thrusters *thr = L->plant->thrusters;
  if (thr) {
    auv_thrusters_step(thr, tau_cmd);
    tau = thr->tau;
  }
  const double *tau_w = L->tau_w_seq + (k - L->seq_k0) * 3 * n;
  const double *vc = L->current_seq ? L->current_seq + (k - L->seq_k0) * 3 : NULL;
  double t1 = now_s();
  L->t_control += t1 - t0;
  if (k % L->every == 0) {
    long long j = k / L->every;
    const auv_plant *p = L->plant;
    const double *cs = L->scratch + n, *sn = L->scratch + 2 * n;
    L->r_t[j] = L->t_tab[k - L->k_base];
    for (int i = 0; i < n; i++) {
      long long o = (j * n + i) * 3;
      double nuc[3], acc[3];
      const double *vci = L->field_kind ? p->current_each + 3 * i : vc; /* a field: each vehicle's own */
      if (vci) current_body(vci, cs[i], sn[i], nuc);
      nu_dot_i(p, i, L->nu + 3 * i, vci ? nuc : NULL, tau + 3 * i, tau_w + 3 * i, acc);
      for (int a = 0; a < 3; a++) {
        L->r_eta[o + a] = L->eta[3 * i + a];
        L->r_nu[o + a] = L->nu[3 * i + a];
        L->r_tau[o + a] = tau[3 * i + a];
        L->r_tau_w[o + a] = tau_w[3 * i + a];
        L->r_f[o + a] = tau[3 * i + a] - L->mass_nominal[3 * i + a] * acc[a]; /* unknown_dynamics */
        if (L->ctrl) { /* the batched DSC law's outputs (per-vehicle laws record theirs from Python) */
          L->r_f_hat[o + a] = L->ctrl->f_hat[3 * i + a];
          L->r_z1[o + a] = L->ctrl->z1[3 * i + a];
          L->r_z2[o + a] = L->ctrl->z2[3 * i + a];
          L->r_nu_d[o + a] = L->ctrl->nu_d[3 * i + a];
          L->r_nu_hat[o + a] = L->ctrl->nu_hat[3 * i + a];
        } else if (L->r_z1) {
          L->r_z1[o + a] = NAN; /* eq. (58) from the true states is filled after the run (ClosedLoop.result) */
        }
      }
      if (L->ctrl) L->r_wnorm[j * n + i] = L->ctrl->wdot_norm[i];
      if (thr) {
        const int nt = thr->n_max;
        for (int a = 0; a < 3; a++) L->r_tau_cmd[o + a] = tau_cmd[3 * i + a];
        for (int q = 0; q < nt; q++) {
          L->r_thrust[(j * n + i) * nt + q] = thr->thrust[nt * i + q];
          L->r_sat[(j * n + i) * nt + q] = thr->saturated[nt * i + q];
        }
      }
    }
    const long long r = (k - L->k_base) * 3 * nl;
    memcpy(L->r_leaders_eta + j * 3 * nl, L->phi_tab + r, sizeof(double) * 3 * nl);
    memcpy(L->r_leaders_eta_dot + j * 3 * nl, L->phi_dot_tab + r, sizeof(double) * 3 * nl);
    if (L->field_kind)
      memcpy(L->r_current + j * 3 * n, p->current_each, sizeof(double) * 3 * n);
    else
      for (int a = 0; a < 3; a++) L->r_current[j * 3 + a] = vc ? vc[a] : 0.0;
    L->rec_count = j + 1;
  }
  double t2 = now_s();
  L->t_record += t2 - t1;
  /* Plant.step */
  auv_plant *p = L->plant;
  memcpy(p->tau, tau, sizeof(double) * 3 * n);
  memcpy(p->tau_w, tau_w, sizeof(double) * 3 * n);
  if (vc) memcpy(p->current, vc, sizeof(double) * 3);
  int before[3], after[3];
  warning_counts(L->d, before);
  L->t_before = L->d->time;
  /* the callback slot is process-global: install ours for this step and put back what was there */
  auv_plant *old = auv_set_plant(p);
  mjfGeneric old_cb = *L->mjcb_control;
  *L->mjcb_control = auv_forces;
  for (int s = 0; s < L->substeps; s++) L->mj_step(L->m, L->d);
  *L->mjcb_control = old_cb;
  auv_set_plant(old);
  warning_counts(L->d, after);
  int warned = before[0] != after[0] || before[1] != after[1] || before[2] != after[2];
  int finite = 1;
  for (int i = 0; i < n && finite; i++)
    for (int a = 0; a < 3; a++) {
      if (!isfinite(L->d->qpos[p->qadr[3 * i + a]]) || !isfinite(L->d->qvel[p->dadr[3 * i + a]])) {
        finite = 0;
        break;
      }
    }
  L->t_step += now_s() - t2;
  if (warned || !finite) {
    L->status = 2;
    L->warned = warned;
    return 2;
  }
  L->k_done = k + 1;
  if (L->field_kind) { /* the field at each vehicle's new position, held over the next step (CurrentFieldStage) */
    double *fx = L->field_scratch, *fy = L->field_scratch + n;
    for (int i = 0; i < n; i++) {
      fx[i] = L->d->qpos[p->qadr[3 * i]];
      fy[i] = L->d->qpos[p->qadr[3 * i + 1]];
    }
    const double t_next = (double)(k + 1) * L->field_dt;
    if (L->field_kind == AUV_FIELD_GRID) {
      if (auv_grid_eval(L->grid, fx, fy, t_next, n, p->current_each)) return L->status = 4;
    } else {
      auv_field_eval(L->math, L->field_kind, L->field_p, fx, fy, t_next, n, L->field_scratch + 2 * n,
                     p->current_each);
    }
  }
  return 0;
}

/* Control steps k0 .. k1 - 1 with the law's own commands; stops at the first failure (see L->status), before a
 * step the channel has no room for (status 3), or after a step whose grid field Python must evaluate (status 4). */
int auv_loop_run(auv_loop *L, long long k0, long long k1) {
  for (long long k = k0; k < k1; k++) {
    int here = chan_here(L, k);
    if (here < 0) return L->status = 3; /* steps k0 .. k - 1 are done (k_done = k) */
    control_step(L, k, here);
    int st = auv_loop_finish(L, k, L->tau_law);
    if (st) return st;
  }
  return 0;
}

/* ------------------------------------------------------------------------------------------- hull clearance */
/* The branch and bound of auv_mujoco.analysis.clearance (module docstring: the error bound, the convex interval
 * around the best point, the closed-form bounds), one pair at a time. */

#define CLR_N0 8         /* cells covering the circle at the start (clearance._N0) */
#define CLR_MAX_LEVELS 24 /* splits of a cell at most (clearance._MAX_LEVELS) */

typedef struct {
  double dx, dy, cp[2], sp[2], aa[2], bb[2], big[2], small[2];
} clr_pair;

typedef struct {
  double *theta, *ct, *st, *g, *g1; /* the cells of the current level: centre, its direction, g and g' there */
  double *next, *nct, *nst;         /* the kept cells: the parents of the next level */
  long long cap;
} clr_cells;

/* g, g' and g'' at the direction (ct, st) (clearance._terms; 1 / s once per ellipse). */
static void clr_terms(const clr_pair *p, double ct, double st, double *g, double *g1, double *g2) {
  double gv = ct * p->dx + st * p->dy;
  double d1 = ct * p->dy - st * p->dx;
  double rho = 0.0;
  for (int e = 0; e < 2; e++) {
    double c = ct * p->cp[e] + st * p->sp[e];
    double s = st * p->cp[e] - ct * p->sp[e];
    double sup = sqrt(p->aa[e] * c * c + p->bb[e] * s * s);
    double inv = 1.0 / sup;
    gv += sup;
    d1 += (p->bb[e] - p->aa[e]) * s * c * inv;
    rho += p->aa[e] * p->bb[e] * (inv * inv * inv);
  }
  *g = gv;
  *g1 = d1;
  *g2 = rho - gv;
}

static int clr_grow(double **a, long long cap) {
  double *p = realloc(*a, (size_t)cap * sizeof(double));
  if (!p) return -1;
  *a = p;
  return 0;
}

static int clr_reserve(clr_cells *w, long long n) {
  if (n <= w->cap) return 0;
  long long cap = w->cap ? w->cap : 64;
  while (cap < n) cap *= 2;
  if (clr_grow(&w->theta, cap) || clr_grow(&w->ct, cap) || clr_grow(&w->st, cap) || clr_grow(&w->g, cap) ||
      clr_grow(&w->g1, cap) || clr_grow(&w->next, cap) || clr_grow(&w->nct, cap) || clr_grow(&w->nst, cap))
    return -1;
  w->cap = cap;
  return 0;
}

static void clr_free(clr_cells *w) {
  free(w->theta);
  free(w->ct);
  free(w->st);
  free(w->g);
  free(w->g1);
  free(w->next);
  free(w->nct);
  free(w->nst);
}

/* The convex interval around the lowest Newton point (clearance._Star). */
typedef struct {
  double theta, g, width, lower;
} clr_star;

static void clr_star_update(clr_star *s, double t, double gv, double d1, double rho_min, double g2_max) {
  if (!(gv < s->g)) return;
  d1 = fabs(d1);
  double slack = rho_min - gv;
  double width = slack > 0.0 ? (sqrt(d1 * d1 + 2.0 * g2_max * slack) - d1) / g2_max : -1.0;
  s->theta = t;
  s->g = gv;
  s->width = width;
  s->lower = width >= 0.0 ? gv - d1 * width : -INFINITY;
}

/* Two Newton steps from the best cell centre t0 (g' = d1, g'' = d2 there), kept within the cell; every value
 * taken lowers *upper (clearance._newton). */
static void clr_newton(const clr_pair *p, double t0, double d1, double d2, double h, double *upper,
                       clr_star *star, double rho_min, double g2_max) {
  double t = t0, gv = INFINITY;
  for (int i = 0; i < 2; i++) {
    double step = d2 > 0.0 ? -d1 / d2 : 0.0;
    t += step;
    if (t < t0 - h) t = t0 - h;
    if (t > t0 + h) t = t0 + h;
    clr_terms(p, cos(t), sin(t), &gv, &d1, &d2);
    if (gv < *upper) *upper = gv;
  }
  clr_star_update(star, t, gv, d1, rho_min, g2_max);
}

/* The branch and bound of one pair to tol: lowers *upper (>= min g) and sets *lower (<= min g). It stops early,
 * returning 2 (else 0; -1 out of memory), at the end of a level where -*upper >= stop (the pair's sd is then
 * surely at least stop); *lower is then the smallest bound of every cell, kept or dropped. The cells it visits do
 * not depend on stop: a later call with a smaller stop goes through the same values and on. */
static int clr_solve(const clr_pair *p, double m, double d, double tol, double stop, clr_cells *w, double *upper,
                     double *lower) {
  double rho_min = p->small[0] * p->small[0] / p->big[0] + p->small[1] * p->small[1] / p->big[1];
  double g2_max = p->big[0] * p->big[0] / p->small[0] + p->big[1] * p->big[1] / p->small[1] + d + p->big[0] +
                  p->big[1];
  clr_star star = {0.0, INFINITY, -1.0, -INFINITY};
  double h = M_PI / CLR_N0;
  double lo = INFINITY;
  long long n = CLR_N0;
  if (clr_reserve(w, 4 * n)) return -1;
  for (int k = 0; k < CLR_N0; k++) {
    w->theta[k] = (k + 0.5) * (2.0 * h);
    w->ct[k] = cos(w->theta[k]);
    w->st[k] = sin(w->theta[k]);
  }
  for (int level = 0; level <= CLR_MAX_LEVELS; level++) {
    long long best = 0;
    double best_g2 = 0.0;
    for (long long c = 0; c < n; c++) {
      double g2;
      clr_terms(p, w->ct[c], w->st[c], &w->g[c], &w->g1[c], &g2);
      if (c == 0 || w->g[c] < w->g[best]) {
        best = c;
        best_g2 = g2;
      }
    }
    if (w->g[best] < *upper) *upper = w->g[best];
    clr_newton(p, w->theta[best], w->g1[best], best_g2, h, upper, &star, rho_min, g2_max);
    long long kept = 0;
    double lo_kept = INFINITY;
    for (long long c = 0; c < n; c++) {
      double lb = w->g[c] - fabs(w->g1[c]) * h - 0.5 * m * h * h;
      double off = fmod(w->theta[c] - star.theta + M_PI, 2.0 * M_PI);
      if (off < 0.0) off += 2.0 * M_PI;
      if (fabs(off - M_PI) + h <= star.width && star.lower > lb) lb = star.lower;
      if (lb < *upper - tol && level < CLR_MAX_LEVELS) {
        w->next[kept] = w->theta[c];
        w->nct[kept] = w->ct[c];
        w->nst[kept] = w->st[c];
        kept++;
        if (lb < lo_kept) lo_kept = lb;
      } else if (lb < lo) {
        lo = lb;
      }
    }
    if (!kept) break;
    if (-*upper >= stop) {
      *lower = lo < lo_kept ? lo : lo_kept;
      return 2;
    }
    if (clr_reserve(w, 4 * kept)) return -1;
    /* the four quarters of each kept cell, in order; their directions by rotating the parent's through the
     * offsets (within a few ulps of cos and sin of the centre: a relative change of g below 1e-13) */
    static const double quarter[4] = {-0.75, -0.25, 0.25, 0.75};
    double co[4], so[4];
    for (int q = 0; q < 4; q++) {
      co[q] = cos(quarter[q] * h);
      so[q] = sin(quarter[q] * h);
    }
    for (long long c = 0; c < kept; c++) {
      double t = w->next[c], pc = w->nct[c], ps = w->nst[c];
      for (int q = 0; q < 4; q++) {
        w->theta[4 * c + q] = t + quarter[q] * h;
        w->ct[4 * c + q] = pc * co[q] - ps * so[q];
        w->st[4 * c + q] = ps * co[q] + pc * so[q];
      }
    }
    n = 4 * kept;
    h /= 4.0;
  }
  *lower = lo;
  return 0;
}

/* Sort idx[0..k) by key, then index (insertion sort: an owner has a few pairs). */
static void clr_sort(long long *idx, long long k, const double *key) {
  for (long long q = 1; q < k; q++) {
    long long i = idx[q];
    long long r = q;
    while (r > 0 && (key[idx[r - 1]] > key[i] || (key[idx[r - 1]] == key[i] && idx[r - 1] > i))) {
      idx[r] = idx[r - 1];
      r--;
    }
    idx[r] = i;
  }
}

/* The numbers g is made of for one pair (clearance._pairs). */
static void clr_fill(clr_pair *p, double dx, double dy, double cp1, double sp1, double cp2, double sp2,
                     const double *ab1, const double *ab2) {
  p->dx = dx;
  p->dy = dy;
  p->cp[0] = cp1;
  p->sp[0] = sp1;
  p->cp[1] = cp2;
  p->sp[1] = sp2;
  const double *ab[2] = {ab1, ab2};
  for (int e = 0; e < 2; e++) {
    p->aa[e] = ab[e][0] * ab[e][0];
    p->bb[e] = ab[e][1] * ab[e][1];
    p->big[e] = ab[e][0] > ab[e][1] ? ab[e][0] : ab[e][1];
    p->small[e] = ab[e][0] < ab[e][1] ? ab[e][0] : ab[e][1];
  }
}

/* auv_clearance_minimise on filled pairs. */
static int clr_core(long long n, const clr_pair *pr, const long long *owner1, const long long *owner2,
                    long long n_owner, double tol_m, double *upper, double *lower) {
  if (n <= 0) return 0;
  int rc = -1;
  double *sd_low = malloc((size_t)n * sizeof(double));  /* -g(theta_c) <= sd */
  double *sd_high = malloc((size_t)n * sizeof(double)); /* closed-form sd upper bound */
  double *mm = malloc((size_t)n * sizeof(double));
  double *dd = malloc((size_t)n * sizeof(double));
  unsigned char *state = calloc((size_t)n, 1); /* 1: solved to tol (or within tol in closed form), 2: stopped */
  long long *start = calloc((size_t)n_owner + 2, sizeof(long long));
  long long *list = malloc((size_t)(2 * n) * sizeof(long long));
  long long *cursor = NULL;
  clr_cells w = {NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, 0};
  if (!sd_low || !sd_high || !mm || !dd || !state || !start || !list) goto done;

  for (long long i = 0; i < n; i++) {
    const clr_pair *p = &pr[i];
    double d = hypot(p->dx, p->dy);
    double ct = d > 0.0 ? -p->dx / d : 1.0, st = d > 0.0 ? -p->dy / d : 0.0;
    double g, g1, g2, radial = 0.0;
    clr_terms(p, ct, st, &g, &g1, &g2); /* g(theta_c) */
    for (int e = 0; e < 2; e++) {
      double c = ct * p->cp[e] + st * p->sp[e];
      double s = st * p->cp[e] - ct * p->sp[e];
      radial += sqrt(p->aa[e] * p->bb[e] / (p->bb[e] * c * c + p->aa[e] * s * s));
    }
    double inscribed = d - p->small[0] - p->small[1];
    double crossing = d - radial > 0.0 ? d - radial : 0.0;
    sd_high[i] = inscribed < crossing ? inscribed : crossing;
    sd_low[i] = -g;
    upper[i] = g;
    lower[i] = -sd_high[i];
    double mv = d + p->big[0] + p->big[1] - p->small[0] * p->small[0] / p->big[0] -
                p->small[1] * p->small[1] / p->big[1];
    mm[i] = mv > 0.0 ? mv : 0.0;
    dd[i] = d;
    if (g - lower[i] <= tol_m) state[i] = 1; /* the closed form is within tol already */
  }

  /* each owner's pairs (CSR), then per owner: the pairs in order of sd_low, solved until the next sd_low is at
   * least H, the smallest certified upper bound of sd among the owner's pairs so far */
  for (long long i = 0; i < n; i++) {
    if (owner1[i] >= 0 && owner1[i] < n_owner) start[owner1[i] + 1]++;
    if (owner2[i] >= 0 && owner2[i] < n_owner && owner2[i] != owner1[i]) start[owner2[i] + 1]++;
  }
  for (long long o = 0; o < n_owner; o++) start[o + 1] += start[o];
  cursor = malloc((size_t)(n_owner + 1) * sizeof(long long));
  if (!cursor) goto done;
  memcpy(cursor, start, (size_t)(n_owner + 1) * sizeof(long long));
  for (long long i = 0; i < n; i++) {
    if (owner1[i] >= 0 && owner1[i] < n_owner) list[cursor[owner1[i]]++] = i;
    if (owner2[i] >= 0 && owner2[i] < n_owner && owner2[i] != owner1[i]) list[cursor[owner2[i]]++] = i;
  }
  for (long long o = 0; o < n_owner; o++) {
    long long a = start[o], b = start[o + 1];
    clr_sort(list + a, b - a, sd_low);
    double high = INFINITY;
    for (long long q = a; q < b; q++)
      if (sd_high[list[q]] < high) high = sd_high[list[q]];
    for (long long q = a; q < b; q++) {
      long long i = list[q];
      if (sd_low[i] >= high) break; /* this pair and every later one: sd >= high >= the owner's clearance */
      if (state[i] == 0 || (state[i] == 2 && -upper[i] < high)) {
        /* unsolved, or stopped early above another owner's bound but not above this one's: solve from the
         * start again (the same cells, further) until its sd is surely >= high or it is solved to tol */
        upper[i] = -sd_low[i];
        int r = clr_solve(&pr[i], mm[i], dd[i], tol_m, high, &w, &upper[i], &lower[i]);
        if (r < 0) goto done;
        state[i] = r == 2 ? 2 : 1;
        if (lower[i] < -sd_high[i]) lower[i] = -sd_high[i]; /* the closed form bounds min g from below too */
      }
      if (-lower[i] < high) high = -lower[i];
    }
  }
  rc = 0;
done:
  free(cursor);
  free(sd_low);
  free(sd_high);
  free(mm);
  free(dd);
  free(state);
  free(start);
  free(list);
  clr_free(&w);
  return rc;
}

int auv_clearance_minimise(long long n, const double *c1, const double *psi1, const double *ab1, const double *c2,
                           const double *psi2, const double *ab2, const long long *owner1, const long long *owner2,
                           long long n_owner, double tol_m, double *upper, double *lower) {
  if (n <= 0) return 0;
  clr_pair *pr = malloc((size_t)n * sizeof(clr_pair));
  if (!pr) return -1;
  for (long long i = 0; i < n; i++)
    clr_fill(&pr[i], c1[2 * i] - c2[2 * i], c1[2 * i + 1] - c2[2 * i + 1], cos(psi1[i]), sin(psi1[i]),
             cos(psi2[i]), sin(psi2[i]), ab1 + 2 * i, ab2 + 2 * i);
  int rc = clr_core(n, pr, owner1, owner2, n_owner, tol_m, upper, lower);
  free(pr);
  return rc;
}

int auv_clearance_dense(long long b, int n, int m, const double *poses, const double *semi, double tol_m,
                        double *out) {
  long long cap = (long long)n * (n - 1) / 2;
  if (b <= 0 || m <= 0) return 0;
  int rc = -1;
  clr_pair *pr = malloc((size_t)(cap > 0 ? cap : 1) * sizeof(clr_pair));
  long long *o1 = malloc((size_t)(cap > 0 ? cap : 1) * sizeof(long long));
  long long *o2 = malloc((size_t)(cap > 0 ? cap : 1) * sizeof(long long));
  double *up = malloc((size_t)(cap > 0 ? cap : 1) * sizeof(double));
  double *lo = malloc((size_t)(cap > 0 ? cap : 1) * sizeof(double));
  double *cs = malloc((size_t)(2 * n) * sizeof(double));
  unsigned char *ok = malloc((size_t)n);
  if (!pr || !o1 || !o2 || !up || !lo || !cs || !ok) goto done;
  for (long long k = 0; k < b; k++) {
    const double *q = poses + 3 * n * k;
    double *res = out + (long long)m * k;
    for (int v = 0; v < n; v++) {
      ok[v] = isfinite(q[3 * v]) && isfinite(q[3 * v + 1]) && isfinite(q[3 * v + 2]);
      cs[2 * v] = ok[v] ? cos(q[3 * v + 2]) : 0.0;
      cs[2 * v + 1] = ok[v] ? sin(q[3 * v + 2]) : 0.0;
    }
    for (int v = 0; v < m; v++) res[v] = INFINITY;
    long long np = 0;
    for (int i = 0; i < n && i < m; i++) { /* every pair with a follower i < j, both finite */
      if (!ok[i]) continue;
      for (int j = i + 1; j < n; j++) {
        if (!ok[j]) continue;
        clr_fill(&pr[np], q[3 * i] - q[3 * j], q[3 * i + 1] - q[3 * j + 1], cs[2 * i], cs[2 * i + 1], cs[2 * j],
                 cs[2 * j + 1], semi + 2 * i, semi + 2 * j);
        o1[np] = i;
        o2[np] = j < m ? j : m;
        np++;
      }
    }
    if (clr_core(np, pr, o1, o2, m, tol_m, up, lo)) goto done;
    for (long long p = 0; p < np; p++) {
      if (-up[p] < res[o1[p]]) res[o1[p]] = -up[p];
      if (o2[p] < m && -up[p] < res[o2[p]]) res[o2[p]] = -up[p];
    }
  }
  rc = 0;
done:
  free(pr);
  free(o1);
  free(o2);
  free(up);
  free(lo);
  free(cs);
  free(ok);
  return rc;
}
