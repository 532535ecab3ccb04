"""``[current] kind = "grid"``: a NetCDF file sampled from the Lamb-Oseen vortex gives the vortex's currents and
run to the interpolation error bound; the file is read in windows; bad files and vehicles outside the grid are
one-line errors naming the key. Needs the ocean extra (xarray, h5netcdf, h5py), which the test extra includes.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import fleet_fixtures as ff
import numpy as np
import pytest
import xarray as xr  # the ocean extra is part of the test extra: missing, these tests fail
from conftest import tool_module
from test_current_fields import _passive, vortex_hand

from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.world.current_grid import OutsideGrid
from auv_mujoco.world.currents import CurrentParams, make_current

mcg = tool_module("make_current_grid")

SMALL_EDDY = {"centre_m": (-1.0, 0.5), "circulation_m2ps": 6.0, "core_radius_m": 3.0, "drift_mps": (0.04, -0.02)}


def _small_grid(path, *, geographic: bool, h: float = 0.5, dt: float = 0.5, x0: float = -9.0):
    x = np.arange(x0, x0 + 16.0 + 1e-9, h)
    y = np.arange(-8.0, 8.0 + 1e-9, h)
    t = np.arange(0.0, 4.0 + 1e-9, dt)
    mcg.write(path, x_m=x, y_m=y, t_s=t, origin_deg=(43.0, 5.0) if geographic else None, eddy=SMALL_EDDY)
    return h, dt


def _interpolation_bound(h: float, dt: float) -> float:
    """|V - bilinear-in-space, linear-in-time V| <= h^2 / 8 (max|V_xx| + max|V_yy|) + dt^2 / 8 max|V_tt|
    (each a linear interpolation's error), the maxima from central differences of the closed form (step 1e-3 m
    or s: relative truncation ~1e-7) over the fleet's region, times 1.1; plus float32 storage, 2^-24 |V|."""
    kw = {"c": SMALL_EDDY["centre_m"], "gamma": 6.0, "rc": 3.0, "drift": SMALL_EDDY["drift_mps"]}
    rng = np.random.default_rng(0)
    e = 1e-3
    worst = np.zeros(3)
    for _ in range(3000):
        x, y, t = rng.uniform(-7, 3), rng.uniform(-5, 5), rng.uniform(0, 2)
        v0 = vortex_hand(x, y, t, **kw)
        for j, (dx, dy, dtt) in enumerate(((e, 0, 0), (0, e, 0), (0, 0, e))):
            d2 = (vortex_hand(x + dx, y + dy, t + dtt, **kw) - 2 * v0 + vortex_hand(x - dx, y - dy, t - dtt, **kw))
            worst[j] = max(worst[j], float(np.abs(d2).max()) / e**2)
    vmax = 6.0 / (2 * math.pi * 3.0) + 0.05
    return 1.1 * (h * h / 8 * (worst[0] + worst[1]) + dt * dt / 8 * worst[2]) + vmax * 2.0**-24


@pytest.mark.parametrize("geographic", [False, True])
def test_a_grid_sampled_from_the_vortex_gives_the_vortex_run(tmp_path, geographic):
    """The eddy sampled on a 0.5 m, 0.5 s grid (local metres, or longitude/latitude about an origin): the current
    each vehicle meets is the closed form at its position within the interpolation bound, and a passive fleet's
    paths are the analytic field's within Gronwall's bound: the water's velocities differ by at most eps, so do
    (damping is monotone) the vehicles', and |dx| <= eps T e^{L T}, L the field's largest gradient (0.11 1/s
    here, the core's rotation)."""
    h, dt = _small_grid(tmp_path / "g.nc", geographic=geographic)
    bound = _interpolation_bound(h, dt)
    grid = {"kind": "grid", "file": str(tmp_path / "g.nc"), "out_of_grid": "error",
            **({"origin_deg": [43.0, 5.0]} if geographic else {})}
    vortex = {"kind": "vortex", **{k: list(v) if isinstance(v, tuple) else v for k, v in SMALL_EDDY.items()}}
    _, _, ag = _passive(grid, duration_s=1.0, dt_s=0.02)
    _, _, av = _passive(vortex, duration_s=1.0, dt_s=0.02)
    kw = {"c": SMALL_EDDY["centre_m"], "gamma": 6.0, "rc": 3.0, "drift": SMALL_EDDY["drift_mps"]}
    eta, t, cur = ag["eta"], ag["t_s"], ag["current_world"]
    want = np.array([[vortex_hand(*eta[k, i, :2], t[k], **kw) for i in range(4)] for k in range(len(t))])
    err = np.abs(cur[..., :2] - want).max()
    assert err <= bound, (err, bound)
    assert err > 0.05 * bound  # the grid is not the closed form: the bound is not vacuous either
    big_l = 6.0 / (2 * math.pi * 9.0)
    path_bound = bound * 1.0 * math.exp(big_l * 1.0)
    dx = np.abs(ag["eta"][..., :2] - av["eta"][..., :2]).max()
    assert dx <= path_bound, (dx, path_bound)


def test_the_grid_reads_only_a_window(tmp_path):
    """The file is read in windows of at most WINDOW_SLICES time slices, over a box around the vehicles, never
    whole: 9 slices of 33 x 33 cells, two vehicles 1 m apart sweeping 8 m over 4 s."""
    from auv_mujoco.world import current_grid

    _small_grid(tmp_path / "g.nc", geographic=False)
    field = make_current(CurrentParams(kind="grid", file=str(tmp_path / "g.nc")), dt_s=0.1, seed=0)
    shapes = []
    for t in np.arange(0.0, 4.0, 0.1):
        x = np.array([-6.0, -5.0]) + 2.0 * t
        field.velocity_world(x, np.array([0.0, 0.5]), float(t))
        shapes.append(field._wu.shape)  # noqa: SLF001 -- what is held
    assert max(s[0] for s in shapes) <= current_grid.WINDOW_SLICES
    assert max(s[1] * s[2] for s in shapes) < 33 * 33 / 2  # a box, not the whole slice
    assert 3 <= field.reads <= 16  # moved along with time and the vehicles, not once per call
    field.close()


BAD_FILES = [
    (lambda ds: ds.drop_vars("vo"), "v_variable", "no variable 'vo'"),
    (lambda ds: ds.assign(uo=ds.uo.assign_attrs(units="cm s-1")), "u_variable", "must be in m/s"),
    (lambda ds: ds.isel(time=[0, 2, 1, 3]), "file", "not strictly monotonic"),
    (lambda ds: ds.assign_coords(depth=[5.0, 10.0]), "depth_m", "no layer at 0 m"),
]


def test_a_bad_grid_file_names_the_key(tmp_path):
    """A missing variable, wrong units, a time that goes back, a depth that is not there: one line each,
    starting with the key to change."""
    _small_grid(tmp_path / "g.nc", geographic=False)
    good = xr.open_dataset(tmp_path / "g.nc", engine="h5netcdf").load()
    for n, (change, key, words) in enumerate(BAD_FILES):
        change(good).to_netcdf(tmp_path / f"bad{n}.nc", engine="h5netcdf")
        with pytest.raises(ConfigError, match=rf"^current\.{key}: .*{words}"):
            make_current(CurrentParams(kind="grid", file=str(tmp_path / f"bad{n}.nc")), dt_s=0.1, seed=0)
    good.close()


def test_out_of_grid_policies(tmp_path):
    _small_grid(tmp_path / "g.nc", geographic=False)
    x, y = np.array([0.0, 30.0]), np.array([0.0, 1.0])
    fields = {p: make_current(CurrentParams(kind="grid", file=str(tmp_path / "g.nc"), out_of_grid=p), dt_s=0.1,
                              seed=0) for p in ("error", "clamp", "zero")}
    with pytest.raises(OutsideGrid, match="outside the grid") as e:
        fields["error"].velocity_world(x, y, 1.0)
    assert e.value.vehicle == 1
    z = fields["zero"].velocity_world(x, y, 1.0)
    c = fields["clamp"].velocity_world(x, y, 1.0)
    edge = fields["clamp"].velocity_world(np.array([7.0]), np.array([1.0]), 1.0)  # x = 7 m: the grid's edge
    assert np.all(z[1] == 0.0) and np.array_equal(c[1], edge[0]) and np.abs(edge).max() > 0
    np.testing.assert_array_equal(z[0], c[0])
    with pytest.raises(OutsideGrid, match="outside the file's times"):
        fields["error"].velocity_world(x[:1], y[:1], 100.0)
    for f in fields.values():
        f.close()


def test_a_vehicle_outside_the_grid_stops_the_run_naming_it(tmp_path):
    """The paper fleet starts at x < 0, a grid that begins at x = 0: under "error" the first evaluation names
    a follower."""
    _small_grid(tmp_path / "g.nc", geographic=False, x0=0.0)
    sc = ff.scenario(current={"kind": "grid", "file": str(tmp_path / "g.nc")}, **{"simulation.duration_s": 0.01})
    with pytest.raises(ConfigError, match=r"^current\.out_of_grid: at t = 0\.000 s F\d .*outside the grid"):
        ClosedLoop(sc).run()


@pytest.mark.slow
def test_a_vehicle_leaving_the_grid_is_exit_2_naming_it(tmp_path, cli):
    _small_grid(tmp_path / "g.nc", geographic=False, x0=0.0)
    text = (Path(__file__).resolve().parents[1] / "scenarios" / "paper.toml").read_text()
    text = text.replace("[paths.base]", '[current]\nkind = "grid"\nfile = "g.nc"\n\n[paths.base]', 1)
    (tmp_path / "s.toml").write_text(text)
    r = cli("run", str(tmp_path / "s.toml"), "--duration", "0.01", "--no-rrd", "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    assert re.search(r"current\.out_of_grid: at t = 0\.000 s F\d .*outside the grid", r.stderr), r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_the_shipped_grid_is_the_eddy_of_paper_eddy():
    """scenarios/data/eddy_grid.nc (tools/make_current_grid.py): at the eddy's core and 10 m out, at 0, 35 and
    61 s, within its 1 m, 10 s interpolation error (1e-3 m/s near the core, 3e-3 at the drift's time steps)."""
    from auv_mujoco.resources import scenarios_dir

    f = make_current(CurrentParams(kind="grid", file=str(scenarios_dir() / "data" / "eddy_grid.nc"),
                                   origin_deg=(43.0, 5.0)), dt_s=0.1, seed=0)
    kw = {"c": (28.0, -2.0), "gamma": 20.0, "rc": 6.0, "drift": (0.0, 0.05)}
    x, y = np.array([28.0, 30.5, 38.0, 20.0]), np.array([-2.0, 0.5, -1.0, 4.0])
    for t in (0.0, 35.0, 61.0):
        want = np.array([vortex_hand(a, b, t, **kw) for a, b in zip(x, y, strict=True)])
        np.testing.assert_allclose(f.velocity_world(x, y, t)[:, :2], want, atol=4e-3)
    f.close()
