"""``[current] kind = "grid"`` in the C loop (``auv_grid_eval``): bit for bit the numpy evaluation
(GridField.velocity_world) at random points and on whole runs that cross the window's time slices and box and the
grid's edge; exact on a field that bilinear interpolation reproduces; a vehicle leaving the grid under "error"
stops the native run with the reference's message. Needs the ocean extra (xarray, h5netcdf, h5py).
"""

from __future__ import annotations

from pathlib import Path

import fleet_fixtures as ff
import numpy as np
import pytest
from conftest import tool_module

from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.world.currents import CurrentParams, make_current

mcg = tool_module("make_current_grid")

EDDY = {"centre_m": (-1.0, 0.5), "circulation_m2ps": 6.0, "core_radius_m": 3.0, "drift_mps": (0.04, -0.02)}


def _eddy_grid(path: Path, *, x: tuple[float, float], y: tuple[float, float], h: float, times: np.ndarray) -> Path:
    """The drifting eddy sampled on the cells x[0]..x[1], y[0]..y[1] (m, spacing h) at the times (float32)."""
    mcg.write(path, x_m=np.arange(x[0], x[1] + 1e-9, h), y_m=np.arange(y[0], y[1] + 1e-9, h), t_s=times,
              origin_deg=None, eddy=EDDY)
    return path


def _linear_grid(path: Path, *, mask_cell: tuple[int, int] | None = None) -> tuple[Path, dict]:
    """uo, vo = a + b x + c y + d t + e x y, sampled exactly (coefficients and nodes are multiples of 2^-4, so
    float32 holds every value exactly): bilinear-in-space, linear-in-time interpolation reproduces such a field
    exactly, so the evaluation is the closed form up to the rounding of a few operations. Local metres, axes
    stored as a model might (latitude-like x decreasing); one cell may be NaN (land)."""
    import h5netcdf

    x = np.arange(-4.0, 4.0 + 1e-9, 0.5)[::-1]  # north, stored decreasing
    y = np.arange(-3.0, 5.0 + 1e-9, 0.25)
    t = np.array([0.0, 0.5, 1.0, 2.0])
    cu = {"a": 0.125, "b": 0.0625, "c": -0.125, "d": 0.25, "e": 0.0625}  # eastward (world y)
    cv = {"a": -0.25, "b": 0.125, "c": 0.0625, "d": -0.125, "e": -0.0625}  # northward (world x)

    def lin(c, gx, gy, tt):
        return c["a"] + c["b"] * gx + c["c"] * gy + c["d"] * tt + c["e"] * gx * gy

    gx, gy = np.meshgrid(x, y, indexing="ij")
    with h5netcdf.File(path, "w") as f:
        f.dimensions = {"time": t.size, "y": x.size, "x": y.size}
        tv = f.create_variable("time", ("time",), "f8")
        tv[:] = t
        tv.attrs.update(units="seconds since 2026-01-01T00:00:00", standard_name="time", axis="T")
        nv = f.create_variable("y", ("y",), "f8")
        nv[:] = x
        nv.attrs.update(units="m", standard_name="projection_y_coordinate", axis="Y")
        ev = f.create_variable("x", ("x",), "f8")
        ev[:] = y
        ev.attrs.update(units="m", standard_name="projection_x_coordinate", axis="X")
        for name, c in (("uo", cu), ("vo", cv)):
            var = f.create_variable(name, ("time", "y", "x"), "f4")
            data = np.stack([lin(c, gx, gy, tt) for tt in t]).astype(np.float32)
            if mask_cell is not None:
                data[:, mask_cell[0], mask_cell[1]] = np.nan
            var[:] = data
            var.attrs.update(units="m s-1")
    return path, {"u": cu, "v": cv, "lin": lin}


def _c_grid(native_lib, field):
    from auv_mujoco.native.bindings import GridBinding

    return GridBinding(native_lib, field)


def _compare_at(native_lib, field, x, y, t):
    """numpy's evaluation (which reads the window those points need), then C's on that window: the same bits."""
    want = field.velocity_world(x, y, t)
    got = _c_grid(native_lib, field).velocity_world(x, y, t)
    assert got is not None, (t, "C handed back a window numpy had just read")
    assert np.array_equal(got, want), (t, np.abs(got - want).max())
    return got


@pytest.mark.parametrize("policy", ["clamp", "zero"])
def test_the_c_grid_is_the_numpy_grid(tmp_path, native_lib, policy):
    """auv_grid_eval against GridField.velocity_world at random points inside, on and outside the grid, next to a
    masked cell, at random times, at the file's own times and before and after them: the same bits. Inside the
    grid and away from the masked cell both are the closed form of a field the interpolation reproduces, to
    1e-14 m/s (a dozen roundings of values below 4 m/s: 2^-52 * 4 * 12 = 1e-14)."""
    path, lin = _linear_grid(tmp_path / "lin.nc", mask_cell=(3, 20))
    field = make_current(CurrentParams(kind="grid", file=str(path), out_of_grid=policy), dt_s=0.1, seed=0)
    rng = np.random.default_rng(7)
    masked_x, masked_y = field.x_m[field.x_m.size - 1 - 3], field.y_m[20]
    n_inside = 0
    for t in [*rng.uniform(0.0, 2.0, 12), 0.0, 0.5, 1.0, 2.0, -0.3, 2.7]:
        x = np.concatenate([rng.uniform(-4.0, 4.0, 40), rng.uniform(-6.0, 6.0, 20), [4.0, -4.0, masked_x + 0.1]])
        y = np.concatenate([rng.uniform(-3.0, 5.0, 40), rng.uniform(-5.0, 7.0, 20), [5.0, -3.0, masked_y - 0.1]])
        got = _compare_at(native_lib, field, x, y, float(t))
        inside = (np.abs(x) <= 4.0) & (y >= -3.0) & (y <= 5.0)
        near_mask = (np.abs(x - masked_x) < 0.5) & (np.abs(y - masked_y) < 0.25)
        assert np.all(got[near_mask] == 0.0)  # a masked cell in the stencil: still water, both ways
        ok = inside & ~near_mask
        if not 0.0 <= t <= 2.0:
            if policy == "zero":
                assert np.all(got == 0.0)
            continue
        n_inside += int(ok.sum())
        want_x, want_y = lin["lin"](lin["v"], x, y, t), lin["lin"](lin["u"], x, y, t)
        np.testing.assert_allclose(got[ok, 0], want_x[ok], rtol=0, atol=1e-14)
        np.testing.assert_allclose(got[ok, 1], want_y[ok], rtol=0, atol=1e-14)
        outside = ~inside
        if policy == "zero":
            assert np.all(got[outside] == 0.0)
        else:  # clamp: the value at the nearest point of the grid
            xc, yc = np.clip(x, -4.0, 4.0), np.clip(y, -3.0, 5.0)
            far = outside & ~((np.abs(xc - masked_x) < 0.5) & (np.abs(yc - masked_y) < 0.25))
            np.testing.assert_allclose(got[far, 0], lin["lin"](lin["v"], xc, yc, t)[far], rtol=0, atol=1e-14)
    assert n_inside > 500
    field.close()


def test_the_c_grid_hands_back_what_it_cannot_do(tmp_path, native_lib):
    """C hands the evaluation back to Python (None) for a point outside the window's box, a time past its last
    slice, and under "error" a vehicle outside the grid or a time outside the file; never otherwise."""
    path = _eddy_grid(tmp_path / "e.nc", x=(-20.0, 20.0), y=(-20.0, 20.0), h=0.5, times=np.arange(0.0, 4.01, 0.5))
    field = make_current(CurrentParams(kind="grid", file=str(path), out_of_grid="error"), dt_s=0.1, seed=0)
    x, y = np.array([0.0, 1.0]), np.array([0.0, -1.0])
    field.velocity_world(x, y, 0.2)
    c = _c_grid(native_lib, field)
    assert c.velocity_world(x, y, 0.3) is not None  # the same cells and slices
    assert c.velocity_world(x + 10.0, y, 0.3) is None  # 20 cells on: beyond the margin of 8
    assert c.velocity_world(x, y, 0.6) is None  # slices 1 and 2: the window holds 0 and 1
    assert c.velocity_world(np.array([0.0, 25.0]), y, 0.3) is None  # outside the grid ("error": Python raises)
    assert c.velocity_world(x, y, 5.0) is None  # after the file's last time
    from auv_mujoco.native.bindings import FILLED

    assert FILLED["auv_grid"] == {f for f, _ in native_lib.ffi.typeof("auv_grid").fields}  # every field, by name
    field.close()


ETA0 = [[-6.0, -0.6, 0.45], [-8.0, 1.4, -0.3], [-7.3, -2.7, 2.9], [-5.5, 2.2, -2.8]]
"""The test fleet's followers 4 m south of their usual start: they run north to the leaders at about 6 m/s,
out of any window's box within a few tenths of a second."""


def _scenario(current: dict, duration_s: float):
    return ff.scenario(current=current, **{"simulation.duration_s": duration_s,
                                           **{f"followers.{i}.eta0": e for i, e in enumerate(ETA0)}})


def _runs(sc, monkeypatch):
    """The scenario on the native loop and on the reference stepper, the same record; each run's numpy
    evaluations (time, the window's first slice and box after it)."""
    from auv_mujoco import native
    from auv_mujoco.world.current_grid import GridField

    calls: list = []
    inner = GridField.velocity_world

    def counted(self, x, y, t):
        out = inner(self, x, y, t)
        calls.append((t, self.window[0], self.window[3]))
        return out

    monkeypatch.setattr(GridField, "velocity_world", counted)
    out = {}
    for mode in ("all", "off"):
        calls.clear()
        with native.override(mode):
            loop = ClosedLoop(sc)
            out[mode] = loop.run().arrays
            out[mode + "-calls"] = list(calls)
            out[mode + "-kind"] = loop.native
            out[mode + "-steps"] = loop.n_steps
    assert out["all-kind"] == "loop" and out["off-kind"] == "none"
    for key in out["off"]:
        assert np.array_equal(out["all"][key], out["off"][key], equal_nan=True), key
    return out


def test_a_grid_run_in_c_is_the_reference_run(tmp_path, monkeypatch):
    """The fleet for 0.45 s over a 0.1 m grid written every 0.15 s: the window moves on in time at 0.15 and 0.3 s
    and its box in between as the fleet runs north, C evaluates every other step, and the record is the
    reference stepper's, bit for bit."""
    path = _eddy_grid(tmp_path / "e.nc", x=(-10.0, 2.0), y=(-6.0, 6.0), h=0.1, times=np.arange(0.0, 0.91, 0.15))
    out = _runs(_scenario({"kind": "grid", "file": str(path)}, 0.45), monkeypatch)
    calls = out["all-calls"]
    assert len(calls) < out["all-steps"] / 50  # C did the rest
    assert {c[1] for c in calls} >= {0, 1, 2}  # time slices 0-1, 1-2, 2-3: read as the time reached them
    box_only = [c for c in calls if abs(c[0] / 0.15 - round(c[0] / 0.15)) > 1e-9]
    assert len(box_only) >= 2 and len({c[2] for c in calls}) >= 4  # boxes read between the times too
    assert np.ptp(out["all"]["current_world"][..., 0]) > 0.05  # the vehicles do meet different water


@pytest.mark.slow
def test_a_grid_run_of_per_vehicle_laws_in_c_is_the_reference_run(tmp_path, monkeypatch):
    """Per-vehicle laws (CRE: NativeVehicleStepper, C's finish step by step) over a grid written every 0.05 s
    for 0.2 s: the window moves on at each slice, and the record is the reference's, bit for bit."""
    path = _eddy_grid(tmp_path / "e.nc", x=(-10.0, 2.0), y=(-6.0, 6.0), h=0.25, times=np.arange(0.0, 0.51, 0.05))
    sc = ff.scenario(current={"kind": "grid", "file": str(path)},
                     **{"simulation.duration_s": 0.2, "controller.kind": "cre", "controller.gains": None,
                        "controller.neural": None, **{f"followers.{i}.eta0": e for i, e in enumerate(ETA0)}})
    out = _runs(sc, monkeypatch)
    assert {c[1] for c in out["all-calls"]} >= {0, 1, 2, 3}
    assert len(out["all-calls"]) < out["all-steps"] / 20


@pytest.mark.parametrize("policy", [pytest.param("clamp", marks=pytest.mark.slow), "zero"])
def test_a_grid_run_over_the_edge_in_c_is_the_reference_run(tmp_path, monkeypatch, policy):
    """The grid ends at x = -5 m, which the fleet crosses in its first 0.3 s: clamped to the edge or still water
    beyond it, the native record is the reference's, bit for bit."""
    path = _eddy_grid(tmp_path / "e.nc", x=(-10.0, -5.0), y=(-6.0, 6.0), h=0.1, times=np.arange(0.0, 1.01, 0.2))
    out = _runs(_scenario({"kind": "grid", "file": str(path), "out_of_grid": policy}, 0.3), monkeypatch)
    beyond = out["all"]["eta"][..., 0] > -5.0
    assert beyond[0].sum() == 0 and beyond[-1].sum() >= 2  # the edge is crossed during the run
    cur = out["all"]["current_world"][..., :2]
    if policy == "zero":
        assert np.all(cur[beyond] == 0.0) and np.all(cur[~beyond] != 0.0)
    else:
        assert np.all(cur[beyond] != 0.0)


def test_leaving_the_grid_stops_the_native_run_as_the_reference(tmp_path):
    """Under "error" the run stops at the step a vehicle leaves the grid, with the reference's one line naming
    the vehicle, on the native loop too."""
    from auv_mujoco import native

    path = _eddy_grid(tmp_path / "e.nc", x=(-10.0, -5.0), y=(-6.0, 6.0), h=0.1, times=np.arange(0.0, 1.01, 0.2))
    sc = _scenario({"kind": "grid", "file": str(path)}, 0.3)
    messages = {}
    for mode in ("all", "off"):
        with native.override(mode), pytest.raises(ConfigError) as e:
            ClosedLoop(sc).run()
        messages[mode] = str(e.value)
    assert messages["all"] == messages["off"]
    assert messages["all"].startswith("current.out_of_grid: at t = 0.")
    assert " F4 at (-5.00" in messages["all"] and "outside the grid" in messages["all"]


def test_the_memory_budget_counts_the_grids_window(tmp_path):
    """estimate_run's ``current`` part: 2 slices x 2 variables x 8 bytes x the layer's 81 x 61 points, times the
    read's factor 3.5 (counted by hand), under key current.file; the window a run really holds is within it."""
    from auv_mujoco.loop.budget import estimate_run

    path = _eddy_grid(tmp_path / "e.nc", x=(-10.0, 6.0), y=(-6.0, 6.0), h=0.2, times=np.arange(0.0, 1.01, 0.2))
    sc = _scenario({"kind": "grid", "file": str(path)}, 0.05)
    est = estimate_run(sc)
    assert est.parts["current"] == 3.5 * 2 * 2 * 8 * 81 * 61
    assert est.keys["current"] == "current.file"
    assert "current" not in estimate_run(_scenario({"kind": "vortex"}, 0.05)).parts
    loop = ClosedLoop(sc)
    loop.run()
    _, wu, wv, _ = loop.current_field.window
    assert 0 < wu.nbytes + wv.nbytes <= est.parts["current"] / 3.5


def test_a_file_of_one_time_is_read_once_and_evaluated_in_c(tmp_path, native_lib):
    """A steady file (one time): one window serves every time, in numpy and in C, the same bits."""
    path = _eddy_grid(tmp_path / "e.nc", x=(-10.0, 4.0), y=(-6.0, 6.0), h=0.5, times=np.array([0.0]))
    field = make_current(CurrentParams(kind="grid", file=str(path)), dt_s=0.1, seed=0)
    x, y = np.array([-2.0, 0.5]), np.array([1.0, -3.0])
    for t in (0.0, 7.5, 1e4):
        _compare_at(native_lib, field, x, y, t)
    assert field.reads == 1
    field.close()
