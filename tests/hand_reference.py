"""Independent hand computations of eq. (3) (Table 1, with the current terms of docs/equations.md) and of the
containment law eqs. (58)-(65), written per vehicle with scalars and explicit loops, sharing no code with the
package (only FeatureMap's random hidden-layer draw V / centres is read, because it is a seeded draw, not a
formula). Also an oracle that replays a recorded run step by step against the scenario it came from.

Tolerances of the oracle (`check_run`): every hand value is propagated from the *recorded* measurements, so the
only differences are round-off and, for the plant, the difference between MuJoCo's integrator and the same
integrator written here in world coordinates. Measured on the test fleets: law signals agree to ~1e-12 of their
scale, the plant step to ~1e-13 m; the tolerances below (1e-8 relative, 1e-9 absolute on states) are 1000x the
measured round-off and still 1e5x smaller than what a 1 % parameter error produces in one control step
(~dt * 1 m/s^2 * 1 % = 1e-5 m/s).
"""

from __future__ import annotations

import math
import zlib

import numpy as np

LAW_RTOL = 1e-8
STATE_ATOL = 1e-9


# ------------------------------------------------------------------------------------------- geometry
def rot(psi: float) -> np.ndarray:
    """R(psi) of eq. (3): body -> world."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap(a: float) -> float:
    """Angle in (-pi, pi]."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w < 0:
        w += 2.0 * math.pi
    w -= math.pi
    return math.pi if w == -math.pi else w


# ------------------------------------------------------------------------------------------- eq. (3)
def vehicle_dict(vp) -> dict:
    """The numbers of a VehicleParams, read field by field (no package arithmetic)."""
    return {"m11": vp.m11_kg, "m22": vp.m22_kg, "m33": vp.m33_kgm2, "dl": tuple(vp.d_lin), "dq": tuple(vp.d_quad),
            "m_rb": vp.rigid_mass_kg, "iz_rb": vp.rigid_inertia_kgm2}


def accel(nu, tau, tau_w, veh: dict, nu_c=None) -> np.ndarray:
    """nu_dot of eq. (3) for one vehicle, term by term.

    Still water:   m11 u_dot = tau_u - tau_w,u + m22 v r - (d11 + d11q |u|) u
                   m22 v_dot = tau_v - tau_w,v - m11 u r - (d22 + d22q |v|) v
                   m33 r_dot = tau_r - tau_w,r - (m22 - m11) u v - (d33 + d33q |r|) r
    With a current nu_c = (uc, vc, 0) (body frame), nu_r = nu - nu_c, added masses a_i = m_ii - rigid_i:
        C_RB(nu) nu = (-m v r, m u r, 0), C_A(nu_r) nu_r = (-a22 vr r, a11 ur r, (a22 - a11) ur vr),
        M_A S(r) nu_c = (-a11 r vc, a22 r uc, 0), damping on nu_r.
    """
    u, v, r = (float(x) for x in nu)
    m11, m22, m33 = veh["m11"], veh["m22"], veh["m33"]
    dl, dq = veh["dl"], veh["dq"]
    if nu_c is None:
        cu, cv, cr = -m22 * v * r, m11 * u * r, (m22 - m11) * u * v
        du, dv, dr = (dl[0] + dq[0] * abs(u)) * u, (dl[1] + dq[1] * abs(v)) * v, (dl[2] + dq[2] * abs(r)) * r
        h = (cu + du, cv + dv, cr + dr)
    else:
        uc, vc = float(nu_c[0]), float(nu_c[1])
        ur, vr = u - uc, v - vc
        m, iz = veh["m_rb"], veh["iz_rb"]
        a11, a22 = m11 - m, m22 - m
        assert iz <= m33
        crb = (-m * v * r, m * u * r, 0.0)
        ca = (-a22 * vr * r, a11 * ur * r, (a22 - a11) * ur * vr)
        d = ((dl[0] + dq[0] * abs(ur)) * ur, (dl[1] + dq[1] * abs(vr)) * vr, (dl[2] + dq[2] * abs(r)) * r)
        mas = (-a11 * r * vc, a22 * r * uc, 0.0)
        h = tuple(crb[i] + ca[i] + d[i] + mas[i] for i in range(3))
    mass = (m11, m22, m33)
    return np.array([(tau[i] - tau_w[i] - h[i]) / mass[i] for i in range(3)])


def f_unknown(nu, tau, tau_w, veh: dict, mbar, nu_c=None) -> np.ndarray:
    """f of eq. (5): Mbar nu_dot = -f + tau. Without a current, docs/equations.md's form
    f = Mbar M^-1 (C nu + D nu + tau_w) + (I - Mbar M^-1) tau is used literally."""
    if nu_c is not None:
        return np.asarray(tau, float) - np.asarray(mbar, float) * accel(nu, tau, tau_w, veh, nu_c)
    u, v, r = (float(x) for x in nu)
    m = (veh["m11"], veh["m22"], veh["m33"])
    dl, dq = veh["dl"], veh["dq"]
    cnu = (-m[1] * v * r, m[0] * u * r, (m[1] - m[0]) * u * v)
    dnu = tuple((dl[i] + dq[i] * abs(x)) * x for i, x in enumerate((u, v, r)))
    return np.array([mbar[i] / m[i] * (cnu[i] + dnu[i] + tau_w[i]) + (1.0 - mbar[i] / m[i]) * tau[i]
                     for i in range(3)])


def _world_acc(q, qd, tau, tau_w, veh, v_c_world):
    """World-frame acceleration (x_dd, y_dd, psi_dd) of a vehicle at the world state (q, qd)."""
    psi = q[2]
    R = rot(psi)
    nu = R.T @ qd
    nu_c = None if v_c_world is None else R.T @ np.array([v_c_world[0], v_c_world[1], 0.0])
    nd = accel(nu, tau, tau_w, veh, nu_c)
    u, v, r = nu
    # d/dt (R nu) = R (nu_dot + S(r) nu), S(r) nu = (-r v, r u, 0)
    return R @ np.array([nd[0] - r * v, nd[1] + r * u, nd[2]])


def plant_step(eta, nu, tau, tau_w, veh, *, h: float, n: int, integrator: str = "RK4", v_c_world=None):
    """n physics steps of size h from (eta, nu), inputs held: MuJoCo's RK4 (classic, on (qpos, qvel)) or its
    semi-implicit Euler, written in world coordinates. Returns (eta, nu) with psi unwrapped."""
    q = np.array(eta, float)
    qd = rot(q[2]) @ np.asarray(nu, float)
    for _ in range(n):
        if integrator == "RK4":
            k1v, k1a = qd, _world_acc(q, qd, tau, tau_w, veh, v_c_world)
            k2v = qd + 0.5 * h * k1a
            k2a = _world_acc(q + 0.5 * h * k1v, k2v, tau, tau_w, veh, v_c_world)
            k3v = qd + 0.5 * h * k2a
            k3a = _world_acc(q + 0.5 * h * k2v, k3v, tau, tau_w, veh, v_c_world)
            k4v = qd + h * k3a
            k4a = _world_acc(q + h * k3v, k4v, tau, tau_w, veh, v_c_world)
            q = q + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
            qd = qd + h / 6.0 * (k1a + 2 * k2a + 2 * k3a + k4a)
        elif integrator == "Euler":
            qd = qd + h * _world_acc(q, qd, tau, tau_w, veh, v_c_world)
            q = q + h * qd
        else:
            raise ValueError(integrator)
    return q, rot(q[2]).T @ qd


# ------------------------------------------------------------------------------------------- the law
def adjacency_from_edges(scenario) -> np.ndarray:
    """a_ij from the scenario's edges (follower <- node, weight), nodes ordered followers then leaders."""
    nodes = list(scenario.follower_names) + list(scenario.leader_names)
    a = np.zeros((len(scenario.follower_names), len(nodes)))
    for dst, src, w in scenario.edges:
        a[nodes.index(dst), nodes.index(src)] = w
    return a


class HandLaw:
    """PNDSC (eqs. 58-65) or NDSC for M followers, one follower at a time, written from docs/equations.md."""

    def __init__(self, *, kind, gains, neural, mbar, dt, adjacency, feature_map, initial=None):
        self.kind = kind
        self.initial = initial  # controllers.gains.InitialState or None (the shipped choices)
        self.k1, self.k2, self.kappa = (np.array(x, float) for x in (gains.k1, gains.k2, gains.kappa))
        self.Gamma, self.kW, self.gamma = gains.Gamma, gains.k_W, gains.gamma_s
        self.neural = neural
        self.mbar = np.array(mbar, float)
        self.dt = dt
        self.a = np.array(adjacency, float)
        self.m = self.a.shape[0]
        self.n_delay = round(neural.t_d_s / dt)
        self.V = None if feature_map.V is None else np.array(feature_map.V)
        self.centres = None if feature_map.centres is None else np.array(feature_map.centres)
        self.scale = np.array([1.0, *neural.nu_scale, *neural.nu_scale, *neural.tau_scale])

    def phi(self, xi) -> np.ndarray:
        xs = np.array([xi[k] / self.scale[k] for k in range(len(xi))])
        cfg = self.neural
        s = cfg.n_hidden
        out = [cfg.bias]
        for k in range(s):
            if cfg.activation == "rbf":
                d2 = sum((xs[1 + j] - self.centres[k, j]) ** 2 for j in range(len(xs) - 1))
                out.append(math.exp(-d2 / (2.0 * cfg.rbf_width ** 2)))
            else:
                pre = sum(self.V[j, k] * xs[j] for j in range(len(xs)))
                if cfg.activation == "sigmoid":
                    x = cfg.sigmoid_a * pre
                    out.append(1.0 / (1.0 + math.exp(-x)) if x >= 0 else math.exp(x) / (1.0 + math.exp(x)))
                else:
                    out.append(math.tanh(pre))
        return np.array(out)

    def z1_alpha(self, eta, nu, phi_l, phi_dot_l):
        m, a = self.m, self.a
        z1, alpha = np.zeros((m, 3)), np.zeros((m, 3))
        for i in range(m):
            s = np.zeros(3)
            feed = np.zeros(3)
            Ri = rot(eta[i][2])
            for j in range(a.shape[1]):
                w = a[i, j]
                if w == 0:
                    continue
                if j < m:
                    other, rate = eta[j], rot(eta[j][2]) @ nu[j]
                else:
                    other, rate = phi_l[j - m], phi_dot_l[j - m]
                d = np.array([eta[i][0] - other[0], eta[i][1] - other[1], wrap(eta[i][2] - other[2])])
                s += w * d
                feed += w * (Ri.T @ rate)
            z1[i] = Ri.T @ s
            alpha[i] = (-self.k1 * z1[i] + feed) / a[i].sum()
        return z1, alpha

    def replay(self, eta, nu, phi_l, phi_dot_l, tau_applied=None) -> dict[str, np.ndarray]:
        """Run the law over recorded measurements (K, M, 3); returns every signal it records, per step.

        tau_applied: the command actually applied (K, M, 3) if it differs from the law's (a tau_fn hook); it
        is what enters xi at the next step. Default: the law's own command.
        """
        K, m = eta.shape[0], self.m
        out = {k: np.zeros((K, m, 3)) for k in ("z1", "z2", "nu_d", "nu_hat", "f_hat", "tau")}
        out["w_hat_dot_norm"] = np.zeros((K, m))
        p = self.neural.n_hidden + 1
        ini = self.initial
        W = np.zeros((m, p, 3))
        if ini is not None and ini.weights == "random":  # What(0): i.i.d. N(0, std^2) from weights_seed
            W = np.random.default_rng(ini.weights_seed).normal(0.0, ini.weights_std, (m, p, 3))
        z1, alpha = self.z1_alpha(eta[0], nu[0], phi_l[0], phi_dot_l[0])
        nu_d = np.zeros((m, 3)) if ini is not None and ini.nu_d == "zero" else alpha.copy()
        nu_hat = nu[0].copy() if self.kind == "pndsc" else np.full((m, 3), np.nan)
        if self.kind == "pndsc" and ini is not None and ini.nu_hat == "zero":
            nu_hat[...] = 0.0
        tau_prev = np.zeros((m, 3))
        for k in range(K):
            z1, alpha = self.z1_alpha(eta[k], nu[k], phi_l[k], phi_dot_l[k])
            nu_del = nu[max(k - self.n_delay, 0)]
            tau_k = np.zeros((m, 3))
            for i in range(m):
                nu_d_dot = (alpha[i] - nu_d[i]) / self.gamma  # (61)
                z2 = nu[k, i] - nu_d[i]  # (62)
                xi = np.concatenate(([1.0], nu[k, i], nu_del[i], tau_prev[i]))
                ph = self.phi(xi)
                f_hat = np.array([sum(W[i, q, c] * ph[q] for q in range(p)) for c in range(3)])
                tau = -self.k2 * z2 + self.mbar[i] * nu_d_dot + f_hat  # (63)
                if self.kind == "pndsc":
                    nt = nu_hat[i] - nu[k, i]
                    nu_hat_dot = (-f_hat + tau - (self.kappa + self.k2) * nt) / self.mbar[i]  # (64)
                    wdot = self.Gamma * (np.outer(ph, nt) - self.kW * W[i])  # (65)
                else:
                    wdot = -self.Gamma * (np.outer(ph, z2) + self.kW * W[i])
                out["z1"][k, i], out["z2"][k, i], out["nu_d"][k, i] = z1[i], z2, nu_d[i]
                out["nu_hat"][k, i], out["f_hat"][k, i], out["tau"][k, i] = nu_hat[i], f_hat, tau
                out["w_hat_dot_norm"][k, i] = math.sqrt(float(np.sum(wdot * wdot)))
                nu_d[i] = nu_d[i] + self.dt * nu_d_dot
                W[i] = W[i] + self.dt * wdot
                if self.kind == "pndsc":
                    nu_hat[i] = nu_hat[i] + self.dt * nu_hat_dot
                tau_k[i] = tau
            tau_prev = tau_k if tau_applied is None else tau_applied[k]
        return out


# ------------------------------------------------------------------------------------------- the oracle
def _close(name, got, want, rtol=LAW_RTOL):
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, f"{name}: shape {got.shape} != {want.shape}"
    if np.isnan(want).all():  # NDSC's absent predictor
        assert np.isnan(got).all(), f"{name}: expected NaN throughout"
        return
    scale = max(1e-12, float(np.nanmax(np.abs(want))) if want.size else 1.0)
    err = float(np.nanmax(np.abs(got - want))) if want.size else 0.0
    assert np.array_equal(np.isnan(got), np.isnan(want)), f"{name}: NaN pattern differs"
    assert err <= rtol * scale, f"{name}: max |recorded - hand| = {err:.3e} (scale {scale:.3e})"


def mass_nominal(scenario) -> np.ndarray:
    s = scenario.controller.nominal_mass_scale
    return np.array([[f.vehicle.m11_kg * s[0], f.vehicle.m22_kg * s[1], f.vehicle.m33_kgm2 * s[2]]
                     for f in scenario.followers])


def check_law(arrays, scenario, feature_map) -> None:
    """The recorded z1, z2, nu_d, nu_hat, f_hat, tau, ||What_dot|| equal the hand law on the recorded inputs."""
    sim, ctl = scenario.simulation, scenario.controller
    law = HandLaw(kind=ctl.kind, gains=ctl.gains, neural=ctl.neural, mbar=mass_nominal(scenario),
                  dt=sim.control_period_s, adjacency=adjacency_from_edges(scenario), feature_map=feature_map,
                  initial=ctl.initial)
    hand = law.replay(arrays["eta"], arrays["nu"], arrays["leaders_eta"], arrays["leaders_eta_dot"])
    for key, want in hand.items():
        _close(key, arrays[key], want)


def check_plant(arrays, scenario, *, atol=STATE_ATOL) -> None:
    """Every recorded step (eta, nu)[k] -> (eta, nu)[k+1] equals the hand integrator of eq. (3) over the
    control period with the recorded tau, tau_w and current; and the recorded f equals eq. (5)."""
    sim = scenario.simulation
    vehs = [vehicle_dict(f.vehicle) for f in scenario.followers]
    mbar = mass_nominal(scenario)
    active = scenario.current.active
    eta, nu, tau, tau_w = arrays["eta"], arrays["nu"], arrays["tau"], arrays["tau_w"]
    cur = arrays["current_world"]
    K, m = eta.shape[:2]
    worst = 0.0
    for k in range(K):
        for i in range(m):
            vc = (cur[k, i] if cur.ndim == 3 else cur[k]) if active else None  # a spatial field: each its own
            nu_c = None if vc is None else rot(eta[k, i, 2]).T @ np.array([vc[0], vc[1], 0.0])
            f = f_unknown(nu[k, i], tau[k, i], tau_w[k, i], vehs[i], mbar[i], nu_c)
            _close(f"f[{k},{i}]", arrays["f"][k, i], f, rtol=1e-9)
            if k + 1 < K:
                e1, n1 = plant_step(eta[k, i], nu[k, i], tau[k, i], tau_w[k, i], vehs[i], h=sim.timestep_s,
                                    n=sim.substeps, integrator=sim.integrator, v_c_world=vc)
                d = np.abs(np.concatenate([e1[:2] - eta[k + 1, i, :2], [wrap(e1[2] - eta[k + 1, i, 2])],
                                           n1 - nu[k + 1, i]]))
                worst = max(worst, float(d.max()))
    assert worst <= atol, f"plant step: max |recorded - hand eq. (3)| = {worst:.3e}"


def innovations(x: np.ndarray, mean, sigma, gamma, dt: float) -> np.ndarray:
    """The standard normals n_k of the exact Gauss-Markov recursion behind a series x (K, ...):
    n_0 = (x_0 - mu) / sigma, n_k = (d_k - a d_{k-1}) / (sigma sqrt(1 - a^2)), d = x - mu, a = exp(-gamma dt)."""
    mean, sigma, gamma = (np.asarray(v, float) for v in (mean, sigma, gamma))
    a = np.exp(-gamma * dt)
    d = x - mean
    n = np.empty_like(d)
    n[0] = d[0] / sigma
    n[1:] = (d[1:] - a * d[:-1]) / (sigma * np.sqrt(1.0 - a * a))
    return n


def disturbance_innovations(arrays, scenario) -> np.ndarray:
    """(K, M, 3) innovations of the recorded tau_w under the scenario's own Gauss-Markov parameters (axes with
    sigma = 0 or a disabled disturbance must equal the mean, 0 when disabled, exactly; their entries are 0)."""
    tw = arrays["tau_w"]
    out = np.zeros_like(tw)
    for i, f in enumerate(scenario.followers):
        d = f.disturbance
        for j in range(3):
            mu = d.mean[j] if d.enabled else 0.0
            sg = d.sigma[j] if d.enabled else 0.0
            if sg == 0:
                assert np.all(tw[:, i, j] == mu), f"tau_w[{i},{j}] must stay at {mu}"
                continue
            out[:, i, j] = innovations(tw[:, i, j], mu, sg, d.gamma_w[j], scenario.simulation.control_period_s)
    return out


def current_check(arrays, scenario):
    """Recorded V_c has the scenario's direction convention: V_c = s (cos d, sin d, 0), d from north (x)
    towards east (y); returns the (K, 2) innovations of (speed, direction) (zeros for constant parts)."""
    c = scenario.current
    vc = arrays["current_world"]
    assert np.all(vc[:, 2] == 0.0)
    speed = np.hypot(vc[:, 0], vc[:, 1])
    out = np.zeros((len(vc), 2))
    dt = scenario.simulation.control_period_s
    if c.speed_sigma_mps == 0:
        np.testing.assert_allclose(speed, c.speed_mps, rtol=1e-12, atol=1e-15)
    else:
        out[:, 0] = innovations(speed, c.speed_mps, c.speed_sigma_mps, c.gamma_speed, dt)
    if c.speed_mps > 0 or c.speed_sigma_mps > 0:
        direction = np.arctan2(vc[:, 1], vc[:, 0])
        direction = c.direction_rad + np.array([wrap(x - c.direction_rad) for x in direction])
        if c.direction_sigma_rad == 0:
            np.testing.assert_allclose(direction, c.direction_rad, rtol=0, atol=1e-12)
        else:
            out[:, 1] = innovations(direction, c.direction_rad, c.direction_sigma_rad, c.gamma_direction, dt)
    return out


def stream_normals(seed: int, *key, n: int) -> np.ndarray:
    """The first n normals of the documented stream SeedSequence(seed, spawn_key=crc32 of each key part)."""
    spawn = tuple(zlib.crc32(k.encode()) if isinstance(k, str) else int(k) for k in key)
    rng = np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=spawn))
    return rng.standard_normal(n)
