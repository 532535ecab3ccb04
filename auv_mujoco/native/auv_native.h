/* The one declaration of everything shared by the native core (auv_native.c) and Python.
 *
 * auv_native.c includes this header, and the build (auv_mujoco/native/_build.py) hands the part between the
 * "cdef begin" and "cdef end" lines to cffi's cdef, so the Python bindings (auv_mujoco/native/bindings.py) set
 * every field by name through the compiled module's ffi, with the offsets and types the C compiler chose.
 * Rules for that part: plain C declarations only (no #include, no #if, no macros other than integer #defines);
 * mjModel, mjData and mjfGeneric come from <mujoco/mujoco.h> (declared opaque for cffi).
 *
 * Every buffer belongs to Python (numpy arrays); the structs only point into them.
 */
#ifndef AUV_NATIVE_H
#define AUV_NATIVE_H

#include <stddef.h>

#include <mujoco/mujoco.h>

/* A time or latency within AUV_STEP_TOL control steps above a whole number of steps counts as that many steps
 * (round-off of t / dt; auv_mujoco.world.channel.STEP_TOL, exported as auv_step_tol for tests/test_layout.py). */
#define AUV_STEP_TOL 1e-9

/* ---- cdef begin ---- */

/* Layouts shared with Python, named once on each side (tests/test_layout.py checks that they agree):
 * AUV_DOF doubles per planar vector, eta = [x, y, psi], nu = [u, v, r], tau (controllers.planar.DOF);
 * a broadcast message (controllers.messages.MSG_*): the pose eta at AUV_MSG_ETA, the world-frame rate eta_dot
 * at AUV_MSG_ETA_DOT, the body velocity nu at AUV_MSG_NU, the time sent at AUV_MSG_SENT; AUV_MSG_SIZE doubles. */
#define AUV_DOF 3
#define AUV_MSG_ETA 0
#define AUV_MSG_ETA_DOT 3
#define AUV_MSG_NU 6
#define AUV_MSG_SENT 9
#define AUV_MSG_SIZE 10
/* a follower's own-measurement buffer (controllers.interface.OWN_*): eta at AUV_OWN_ETA, nu at AUV_OWN_NU, the
 * time at AUV_OWN_T, the force applied over the previous step at AUV_OWN_TAU; AUV_OWN_SIZE doubles. */
#define AUV_OWN_ETA 0
#define AUV_OWN_NU 3
#define AUV_OWN_T 6
#define AUV_OWN_TAU 7
#define AUV_OWN_SIZE 10
extern const double auv_step_tol; /* = AUV_STEP_TOL */

typedef void (*auv_npy_loop)(char **args, const ptrdiff_t *dims, const ptrdiff_t *steps, void *data);

/* MuJoCo's mj_step, passed in at run time from the libmujoco the Python bindings loaded (never linked). */
typedef void (*auv_mj_step_fn)(const mjModel *m, mjData *d);

/* One float64 -> float64 elementwise function: numpy's inner loop, or libm when fn is NULL. */
typedef struct {
  auv_npy_loop fn;
  void *data;
} auv_func;

typedef struct {
  auv_func sin, cos, tanh, exp;
} auv_math;

/* The spatial current fields the C core evaluates (auv_mujoco.world.current_models.FIELD_IN_C). */
#define AUV_FIELD_NONE 0
#define AUV_FIELD_VORTEX 1
#define AUV_FIELD_SHEAR 2
#define AUV_FIELD_GRID 3

/* V (n, 3) of field `kind` (parameters p) at the positions x, y (n,) at time t; scratch (2 n). */
void auv_field_eval(const auv_math *math, int kind, const double *p, const double *x, const double *y, double t,
                    int n, double *scratch, double *out);

/* A gridded field (auv_mujoco.world.current_grid.GridField): the file's time and world axes, and the window of
 * it Python has read: time slices w0 .. w0 + ns - 1 of the cells x0 .. x1, y0 .. y1 (world indices, inclusive). */
typedef struct {
  int policy;               /* out_of_grid: 0 error, 1 clamp, 2 zero (current_grid.OUT_OF_GRID) */
  int n_t, nx, ny;
  const double *t_s;        /* (n_t,) the file's times, s, increasing */
  const double *x_m, *y_m;  /* (nx,), (ny,) the world axes (north, east), m, increasing */
  int w0, ns;               /* the window's first time slice and its number of slices (0: none read) */
  int x0, x1, y0, y1;       /* the window's cells */
  const double *wu, *wv;    /* (ns, x1 - x0 + 1, y1 - y0 + 1) world x and y water velocity, m/s */
} auv_grid;

/* GridField.velocity_world, the same operations in the same order, into out (n, 3): 0, or 1 when Python must
 * evaluate instead (a stencil or a time slice outside the window, which Python reads; or out_of_grid = "error"
 * with a vehicle outside the grid, next to a masked cell, or a time outside the file: Python raises). */
int auv_grid_eval(const auv_grid *g, const double *x, const double *y, double t, int n, double *out);

/* The followers' thrusters (reference: auv_mujoco.plant.thrusters.ThrusterBank; docs/thrusters.md): allocation
 * of the law's body-frame command, exact first-order dynamics over a control period, rate limit and bounds.
 * Arrays are padded to n_max thrusters per vehicle; a vehicle with count 0 applies its command as it is. */
typedef struct {
  int m;                  /* M vehicles */
  int n_max;              /* thrusters per vehicle (padded) */
  const int *count;       /* (M,) each vehicle's own thrusters */
  const double *B;        /* (M, 3, n_max) allocation matrices */
  const double *P;        /* (M, 2^n_max, n_max, 3) weighted pseudo-inverses of every subset of free thrusters */
  const double *lo, *hi;  /* (M, n_max) -max_reverse_N, max_forward_N */
  const double *lag;      /* (M, n_max) 1 - exp(-dt / time_constant_s) */
  const double *max_step; /* (M, n_max) rate_limit_Nps * dt (inf: none) */
  const int *quadratic;   /* (M, n_max) 1: quadratic propeller map */
  double *state;          /* (M, n_max) thrust (linear) or propeller command (quadratic), advanced in place */
  double *thrust;         /* (M, n_max) output: the thrust over the step */
  double *saturated;      /* (M, n_max) output: 1.0 where the allocation clipped the thruster's share */
  double *tau;            /* (M, 3) output: the achieved body-frame force */
  double *t_cmd;          /* (M, n_max) scratch: the allocated thrust commands */
} auv_thrusters;

/* The plant: M followers of eq. (3) in one MjData (reference: auv_mujoco.plant.fleet.Plant). */
typedef struct {
  mjData *d;              /* the MjData this plant drives; the callback leaves any other one alone */
  const auv_math *math;
  int n;                  /* M */
  int profile;            /* accumulate the wall time spent in the callback */
  const int *qadr;        /* (M, 3) qpos addresses of x, y, yaw */
  const int *dadr;        /* (M, 3) dof addresses */
  const int *body;        /* (M,) hull body ids: the wrench goes to xfrc_applied[body] (force x, y; torque z) */
  const double *mass;     /* (M, 3) diag(M) */
  const double *rigid;    /* (M, 3) diag(M_RB) */
  const double *added;    /* (M, 3) diag(M_A) */
  const double *d_lin;    /* (M, 3) */
  const double *d_quad;   /* (M, 3) */
  const double *mj_mass;  /* (M, 3) MuJoCo's own m, m, Izz */
  double *tau;            /* (M, 3) body-frame thrust held over the step */
  double *tau_w;          /* (M, 3) disturbance held over the step */
  double *current;        /* (3,) world-frame current V_c */
  double *current_each;   /* (M, 3) each vehicle's world-frame current (a spatial field) */
  int has_current;        /* 0: none; 1: current; 2: current_each */
  double *scratch;        /* (3 M): psi, cos, sin */
  auv_thrusters *thrusters; /* NULL: the commands are applied as they are */
  double forces_s;        /* output: wall time inside the callback (while profile is on) */
  long long n_calls;      /* output: number of callback evaluations */
} auv_plant;

/* The containment law of every follower, vectorised over M (controllers/dsc.py). */
typedef struct {
  const auv_math *math;
  int m;                  /* M followers */
  int n_leaders;          /* L */
  int n_in;               /* length of xi (10) */
  int n_hidden;           /* s */
  int n_feat;             /* s + 1 */
  int activation;         /* 0 sigmoid, 1 tanh, 2 rbf */
  int kind;               /* 0 PNDSC, 1 NDSC */
  int n_delay;            /* t_d in control periods */
  const int *nb_ptr;      /* (M + 1) CSR rows of the in-neighbours (a_ij != 0), node index j */
  const int *nb_idx;
  const double *nb_w;     /* a_ij */
  const double *deg;      /* (M,) d_i = sum_j a_ij */
  const double *k1, *k2, *kappa_k2;  /* (3,) each; kappa_k2 = kappa + k2 */
  const double *M_bar;    /* (M, 3) */
  const double *in_scale; /* (n_in,) */
  const double *V;        /* (n_in, s) sigmoid/tanh input weights */
  const double *centres;  /* (s, n_in - 1) rbf centres */
  double Gamma, k_W, gamma_s, dt, bias, half_a, rbf_den;
  /* internal state (controllers.dsc.DSCState, advanced by forward Euler at every step) */
  double *W_hat;          /* (M, s+1, 3) */
  double *nu_hist;        /* (n_delay + 1, M, 3) ring buffer */
  long long *hist_pos;    /* (1,) */
  double *nu_d_state;     /* (M, 3) */
  double *nu_hat_state;   /* (M, 3) */
  double *tau_prev;       /* (M, 3) */
  /* this step's values (controllers.dsc.DSCOutputs) */
  double *z1, *z2, *alpha, *nu_d, *nu_d_dot, *f_hat, *nu_hat, *tau; /* (M, 3) */
  double *phi;            /* (M, s+1) */
  double *wdot_norm;      /* (M,) */
  double *scratch;        /* see auv_ctrl_scratch_len() */
  /* a non-ideal network (auv_mujoco.world.channel): what each receiver holds per CSR edge, or NULL (ideal) */
  const double *edge_msg; /* (E, 10) [eta, eta_dot, nu, sent_s]; nb_w and deg are then the channel's own arrays */
  int dead_reckon;        /* 1: a neighbour's pose is its held pose + held rate * (t_now - sent_s) */
  double t_now;           /* the time of the step (set by the loop) */
} auv_ctrl;

/* The acoustic channel's steps 2 and 3 (broadcasts, then arrivals) of one control step (reference:
 * auv_mujoco.world.channel.Channel.process; every array belongs to that Channel object, which reads and writes the
 * same state). E edges in CSR order, N nodes (followers, then leaders). */
typedef struct {
  int n_nodes, n_edges;
  const int *receiver;            /* (E,) node index of each edge's receiver */
  const int *out_ptr, *out_edges; /* (N + 1), (E,): the edges of sender j are out_edges[out_ptr[j] .. out_ptr[j+1]) */
  const int *lat_kind, *loss_kind, *draws;  /* (E,) 0 none 1 fixed 2 uniform 3 range; 0 none 1 Bernoulli 2 G-E */
  const double *lat_value, *lat_min, *lat_max, *lat_c, *lat_proc;
  const double *p, *p_gb, *p_bg, *loss_good, *loss_bad, *max_range;  /* (E,) */
  const double *period, *jitter;  /* (N,) broadcast period (0: every step) and jitter, s */
  long long *next_tx, *tx_n;      /* (N,) the step of the next broadcast (-1: every step), its number n */
  int u_width, ut_width;          /* uniforms drawn ahead per edge and per sender */
  double *u, *ut;                 /* (E, u_width), (N, ut_width) */
  long long *u_pos, *ut_pos;      /* (E,), (N,) the next unused draw */
  unsigned char *bad;             /* (E,) Gilbert-Elliott state */
  const unsigned char *link_up, *vehicle_up;  /* (E,), (N,) */
  const double *quant;            /* (4,) quantisation steps: position, angle, speed, rate (0: none) */
  double *held;                   /* (E, 10) what each receiver holds: [eta, eta_dot, nu, sent_s] */
  long long *sent, *delivered;    /* (E,) */
  int pend_cap;                   /* slots per edge */
  long long *pend_n, *pend_min;   /* (E,) messages on the way, earliest arrival step (LLONG_MAX: none) */
  long long *pend_step;           /* (E, pend_cap) arrival steps, in the order sent */
  double *pend_msg;               /* (E, pend_cap, 10) */
  long long log_cap;
  long long *log_n;               /* (1,) rows used */
  long long *log_step, *log_edge; /* (log_cap,) every message kept: arrival step, edge, sent time */
  double *log_sent;
  double **inbox;                 /* (E,) or NULL: per-vehicle laws' inbox buffers, each a copy of its held row */
  double dt;
} auv_channel;

/* The closed loop around one plant and one law (auv_mujoco/loop/closed_loop.py). */
typedef struct {
  const mjModel *m;
  mjData *d;
  auv_mj_step_fn mj_step;     /* libmujoco's mj_step */
  mjfGeneric *mjcb_control;   /* libmujoco's mjcb_control slot (process-global) */
  auv_plant *plant;
  auv_ctrl *ctrl;
  const auv_math *math;
  int n;                  /* M */
  int n_leaders;          /* L */
  int substeps;           /* physics steps per control step */
  int every;              /* record one control step in `every` */
  const int *mocap;       /* (L,) mocap index of each leader */
  const double *phi_tab, *phi_dot_tab;  /* (W, L, 3) leaders' poses and rates of steps k_base .. k_base + W - 1 */
  const double *t_tab;    /* (W,) time of the same steps (ClosedLoop's LeadersTable window) */
  long long k_base;       /* the control step of row 0 of phi_tab, phi_dot_tab and t_tab */
  const double *mass_nominal;           /* (M, 3) Mbar of the recorded f */
  const double *tau_w_seq;              /* (B, M, 3) disturbance of steps seq_k0 .. seq_k0 + B - 1 */
  const double *current_seq;            /* (B, 3) current of the same steps, or NULL without current */
  long long seq_k0;
  /* a spatial current field evaluated after each step at every vehicle's new position and t_k+1, into
   * plant->current_each (auv_mujoco.world.current_fields; 0: none) */
  int field_kind;         /* AUV_FIELD_VORTEX, AUV_FIELD_SHEAR or AUV_FIELD_GRID */
  const double *field_p;  /* its parameters (vortex_params, shear_params) */
  const auv_grid *grid;   /* AUV_FIELD_GRID: the grid and its window (NULL otherwise) */
  double field_dt;        /* the control period: t_k+1 = (k + 1) field_dt */
  double *field_scratch;  /* (4 M): x, y, then auv_field_eval's scratch */
  /* recorder arrays (trajectory.npz layout) */
  double *r_t, *r_eta, *r_nu, *r_tau, *r_tau_w, *r_f, *r_f_hat, *r_z1, *r_z2, *r_nu_d, *r_nu_hat, *r_wnorm;
  double *r_leaders_eta, *r_leaders_eta_dot, *r_current;
  double *r_tau_cmd, *r_thrust, *r_sat;   /* with thrusters only (NULL otherwise): tau_cmd, thrust_N, thrust_saturated */
  long long rec_count;    /* samples written */
  /* this step's measurement and command */
  double *eta, *nu;       /* (M, 3) measured (psi wrapped) */
  double *tau_law;        /* (M, 3) the law's command */
  double *scratch;        /* (3 M) raw psi, cos, sin */
  /* per-vehicle laws (ctrl == NULL): the ideal channel's buffers (auv_mujoco.loop.fanout.Fanout) */
  int n_edges;
  const int *edge_src;    /* (E,) node index of each edge's sender (followers 0..M-1, then leaders) */
  double **own_buf;       /* (M,) each follower's [eta, nu, t, tau_applied] (AUV_OWN_SIZE,) */
  double **edge_buf;      /* (E,) each edge's [eta, eta_dot, nu, t_sent] (10,) */
  double *node;           /* (N, 10 + 3) scratch: every node's broadcast, then psi, cos, sin of the N nodes */
  /* a non-ideal network: the channel runs inside auv_loop_run and auv_loop_measure (NULL: ideal, or in Python) */
  auv_channel *chan;
  long long chan_skip;    /* the step whose channel step Python has done (events, topology switches), or -1 */
  /* outcome of the last call */
  long long k_done;       /* control steps completed (the next k) */
  int status;             /* output: 0 ok, 1 non-finite command, 2 the plant diverged, 3 the channel needs service,
                           * 4 step k_done - 1 is done but the grid field at k_done needs Python (auv_grid_eval) */
  int bad;                /* output: follower with the non-finite command (status 1) */
  int warned;             /* output: a MuJoCo warning was raised (status 2) */
  double t_before;        /* output: simulated time before the failed plant step (status 2) */
  /* wall time, s */
  double t_control, t_record, t_step;
} auv_loop;

int auv_mujoco_header_version(void);      /* mjVERSION_HEADER of the headers it was compiled with */
const char *auv_source_sha256(void);      /* sha256 of auv_native.h + auv_native.c at build time */
auv_plant *auv_set_plant(auv_plant *p);   /* the plant the callback serves in this thread; returns the old one */
void auv_forces(const mjModel *m, mjData *d);  /* the mjcb_control callback */
void auv_thrusters_step(auv_thrusters *t, const double *tau_cmd);  /* one control step; result in t->tau */
/* numpy's float64 -> float64 inner loop of the unary ufunc object `ufunc` (a PyUFuncObject named `name`) into
 * out; returns 0 (and NULLs) when it has none (numpy_loops.c). */
int auv_numpy_loop(const void *ufunc, const char *name, auv_func *out);
void auv_apply(const auv_math *mf, int which, const double *x, double *y, long long n);
void auv_wrap(const double *x, double *y, long long n);
/* The AR(1) recurrence of S streams over T samples (auv_mujoco.world.disturbances.ar1_filter): out holds b n_k on
 * entry and y_k on return, y_k = (b n_k) + z_{k-1}, z_k = y_k a; z holds z_{-1} on entry and z_{T-1} on return. */
void auv_ar1(const double *a, double *z, double *out, long long T, long long S);
long long auv_ctrl_scratch_len(int m, int n_leaders, int n_in, int n_hidden);
void auv_ctrl_step(auv_ctrl *c, const double *eta, const double *nu, const double *lphi, const double *lphid);
void auv_loop_control(auv_loop *L, long long k);
int auv_loop_measure(auv_loop *L, long long k);  /* leaders, measurement and the inboxes (ctrl == NULL); 3: see auv_channel_ready */
int auv_loop_finish(auv_loop *L, long long k, const double *tau);
/* 0 when the channel has room for step k whatever it does (buffered draws, a free slot per edge, log rows), else 1:
 * Python's Channel.service() must run first. */
int auv_channel_ready(const auv_channel *c, long long k);
void auv_channel_step(auv_channel *c, long long k, const double *node);  /* node: (N, 10) broadcasts */
int auv_loop_run(auv_loop *L, long long k0, long long k1);

/* Hull clearance (reference: auv_mujoco.analysis.clearance._minimise; the proof is that module's docstring): per
 * pair of ellipses (centres c (n, 2), headings psi (n,), semi-axes ab (n, 2)), upper[p] >= min_theta g >= lower[p]
 * of the support-function gap g, for the pairs that may hold an owner's clearance (owner1, owner2 in
 * [0, n_owner]; n_owner is nobody); the other pairs keep upper = g(theta_c) and their closed-form lower bound.
 * Returns 0, or -1 when out of memory. */
int auv_clearance_minimise(long long n, const double *c1, const double *psi1, const double *ab1, const double *c2,
                           const double *psi2, const double *ab2, const long long *owner1, const long long *owner2,
                           long long n_owner, double tol_m, double *upper, double *lower);
/* Every follower's clearance at each of b samples from every pair of vehicles (poses (b, n, 3), followers first,
 * m of them; semi-axes (n, 2)): out (b, m), +inf without another finite vehicle. Returns 0, or -1 when out of
 * memory. */
int auv_clearance_dense(long long b, int n, int m, const double *poses, const double *semi, double tol_m,
                        double *out);

/* ---- cdef end ---- */

#endif /* AUV_NATIVE_H */
