"""``[current] kind = "grid"``: an ocean model's currents from a NetCDF file (CF conventions), read with xarray.

The file holds the eastward and northward water velocity (``u_variable``, ``v_variable``, in m/s) over time,
optionally depth, and a rectilinear horizontal grid: either local metres (coordinates with units ``m``:
``projection_x_coordinate`` / axis X eastward, ``projection_y_coordinate`` / axis Y northward) or longitude and
latitude (units ``degrees_east`` / ``degrees_north``), converted to the testbed's north/east metres about
``origin_deg`` on the local tangent plane (x = R (lat - lat0), y = R cos(lat0) (lon - lon0), R = 6371008.8 m,
radians). Time is CF time (``units = "seconds since ..."``, decoded by xarray); the simulation's t = 0 is
``start_time`` (ISO 8601; empty: the file's first time). The plant is planar: one depth layer is chosen by value
(``depth_m``).

The file is opened once and read in windows: a few time slices (:data:`WINDOW_SLICES`) of that one layer, over
the box of cells around the fleet (with a margin), read again when the time or a vehicle leaves it; so memory
does not grow with the file. Between slices V is linear in time; within a slice it is bilinear in space
(the linear interpolation of a rectilinear grid). A vehicle outside the grid, or a time outside the file, follows
``out_of_grid``: ``error`` (the run stops, exit 2, naming the vehicle), ``clamp`` (the nearest edge of the grid,
or the first or last time) or ``zero`` (still water there). A masked cell (NaN, e.g. land) in a vehicle's stencil
counts as outside the grid.

The native loop evaluates the same in C (``auv_grid_eval``, the same operations in the same order) on the window
read here; a step whose vehicles or time leave the window, or that must raise the "error", comes back to
:meth:`GridField.velocity_world`, which reads the next window (``auv_mujoco.native.bindings.GridBinding``).

xarray, h5netcdf and h5py are the ``ocean`` extra (``pip install 'auv-mujoco[ocean]'``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.world.current_models import FIELD_IN_C

EARTH_RADIUS_M = 6371008.8
"""The mean Earth radius (IUGG) of the local tangent-plane conversion."""

WINDOW_SLICES = 2
"""Time slices read from the file at once (the window moves forward as the run goes)."""

OUT_OF_GRID = ("error", "clamp", "zero")
"""What a vehicle outside the grid (or a time outside the file) gets."""

_MPS = {"m s-1", "m/s", "m s**-1", "m.s-1", "meter second-1", "meters second-1", "metre second-1",
        "metres second-1", "m s^-1", "meters/second", "metres/second"}
_METRES = {"m", "meter", "meters", "metre", "metres"}


class OutsideGrid(Exception):
    """A vehicle (index ``vehicle``) outside the grid under ``out_of_grid = "error"``."""

    def __init__(self, vehicle: int, message: str) -> None:
        super().__init__(message)
        self.vehicle = vehicle


def _open(path: str) -> Any:
    try:
        import xarray as xr
    except ImportError:
        raise ConfigError("current.kind: 'grid' needs xarray, h5netcdf and h5py: "
                          "pip install 'auv-mujoco[ocean]'") from None
    if not path:
        raise ConfigError("current.file: kind 'grid' needs a NetCDF file")
    if not Path(path).is_file():
        raise ConfigError(f"current.file: no such file {path}")
    try:
        return xr.open_dataset(path, engine="h5netcdf", decode_times=True, cache=False)
    except Exception as e:  # a file that is not NetCDF-4 / HDF5, or CF time that cannot be decoded
        raise ConfigError(f"current.file: cannot read {path} as NetCDF: {type(e).__name__}: {e}") from None


def _axis_of(ds: Any, dim: str) -> str:
    """'time', 'depth', 'north' or 'east' for a dimension of the velocity (from its coordinate's CF attributes)."""
    if dim not in ds.coords:
        raise ConfigError(f"current.file: dimension {dim!r} has no coordinate variable")
    c = ds[dim]
    a = c.attrs
    units = str(a.get("units", "")).strip()
    std = str(a.get("standard_name", ""))
    axis = str(a.get("axis", "")).upper()
    if np.issubdtype(c.dtype, np.datetime64) or axis == "T" or std == "time":
        return "time"
    if axis == "Z" or std in ("depth", "altitude") or dim == "depth":
        return "depth"
    if units.startswith("degrees_north") or std in ("latitude", "projection_y_coordinate") or axis == "Y":
        return "north"
    if units.startswith("degrees_east") or std in ("longitude", "projection_x_coordinate") or axis == "X":
        return "east"
    raise ConfigError(f"current.file: cannot tell what dimension {dim!r} is (give its coordinate a CF axis, "
                      "standard_name or units)")


def _increasing(name: str, values: np.ndarray) -> None:
    if values.size > 1 and not np.all(np.diff(values) > 0):
        raise ConfigError(f"current.file: {name} is not strictly monotonic")


class GridField:
    """The ``grid`` current of ``[current]`` p: ``velocity_world(x_m, y_m, t_s)`` (M, 3)."""

    def __init__(self, p: Any) -> None:
        self.policy = p.out_of_grid
        ds = self._ds = _open(p.file)
        for key, name in (("u_variable", p.u_variable), ("v_variable", p.v_variable)):
            if name not in ds.data_vars:
                raise ConfigError(f"current.{key}: the file has no variable {name!r} "
                                  f"(it has {', '.join(map(str, ds.data_vars)) or 'none'})")
            units = str(ds[name].attrs.get("units", "")).strip()
            if units not in _MPS:
                raise ConfigError(f"current.{key}: {name!r} must be in m/s (units = \"m s-1\"), got units "
                                  f"{units!r}")
        u, v = ds[p.u_variable], ds[p.v_variable]
        if u.dims != v.dims:
            raise ConfigError(f"current.v_variable: {p.v_variable!r} has dimensions {v.dims}, {p.u_variable!r} "
                              f"{u.dims}")
        axes = {_axis_of(ds, d): d for d in u.dims}
        if len(axes) != len(u.dims) or not {"time", "north", "east"} <= set(axes):
            raise ConfigError(f"current.file: {p.u_variable!r} must have dimensions time, [depth,] north and east "
                              f"(latitude or y, longitude or x); it has {u.dims}")
        sel: dict[str, int] = {}
        if "depth" in axes:
            depths = np.asarray(ds[axes["depth"]].values, dtype=float)
            hit = np.flatnonzero(np.abs(depths - p.depth_m) <= 1e-3)
            if hit.size == 0:
                raise ConfigError(f"current.depth_m: no layer at {p.depth_m:g} m (the file's: "
                                  f"{', '.join(f'{d:g}' for d in depths)})")
            sel[axes["depth"]] = int(hit[0])
        order = (axes["time"], axes["north"], axes["east"])
        self._u = u.isel(sel).transpose(*order).variable  # lazy: nothing is read until a window is
        self._v = v.isel(sel).transpose(*order).variable
        times = ds[axes["time"]].values
        if not np.issubdtype(times.dtype, np.datetime64):
            raise ConfigError(f"current.file: time {axes['time']!r} is not CF time (units \"seconds since ...\")")
        start = times[0] if not p.start_time else _datetime(p.start_time)
        self.t_s = (times - start) / np.timedelta64(1, "ns") * 1e-9
        _increasing(f"time {axes['time']!r}", self.t_s)
        north = np.asarray(ds[axes["north"]].values, dtype=float)
        east = np.asarray(ds[axes["east"]].values, dtype=float)
        nu, eu = (str(ds[axes[a]].attrs.get("units", "")).strip() for a in ("north", "east"))
        self.geographic = nu.startswith("degrees")
        if self.geographic != eu.startswith("degrees"):
            raise ConfigError("current.file: one horizontal coordinate is in degrees, the other not")
        if self.geographic:
            lat0, lon0 = (math.radians(a) for a in p.origin_deg)
            north = EARTH_RADIUS_M * (np.radians(north) - lat0)
            east = EARTH_RADIUS_M * math.cos(lat0) * (np.radians(east) - lon0)
        else:
            for name, units in ((axes["north"], nu), (axes["east"], eu)):
                if units not in _METRES:
                    raise ConfigError(f"current.file: coordinate {name!r} must be in m or degrees, got units "
                                      f"{units!r}")
        self._flip = (north.size > 1 and north[0] > north[-1], east.size > 1 and east[0] > east[-1])
        self.x_m = north[::-1] if self._flip[0] else north  # world x: north
        self.y_m = east[::-1] if self._flip[1] else east  # world y: east
        _increasing(f"coordinate {axes['north']!r}", self.x_m)
        _increasing(f"coordinate {axes['east']!r}", self.y_m)
        if self.x_m.size < 2 or self.y_m.size < 2:
            raise ConfigError("current.file: the grid needs at least 2 points in each horizontal direction")
        self._w0 = -1  # first time slice of the window held
        self._wu = self._wv = np.zeros((0,))
        self._wbox = (0, -1, 0, -1)  # its cells (world indices x0, x1, y0, y1)
        self.reads = 0
        """How many windows have been read from the file."""

    c_kind = FIELD_IN_C["grid"]
    """The C core evaluates the grid too (AUV_FIELD_GRID, ``auv_grid_eval``) on the window read here, and hands
    a step back to :meth:`velocity_world` when it needs another window (or an error is due)."""
    c_params = np.zeros(1)
    """No analytic parameters (the C core reads :attr:`window` instead)."""

    @property
    def window(self) -> tuple[int, np.ndarray, np.ndarray, tuple[int, int, int, int]]:
        """What is held: the first time slice (-1: nothing read yet), the world x and y velocity (slices, x
        cells, y cells) and the cells' box (x0, x1, y0, y1), world indices, inclusive."""
        return self._w0, self._wu, self._wv, self._wbox

    def close(self) -> None:
        self._ds.close()

    # ------------------------------------------------------------------ the window
    def _window(self, i: int, box: tuple[int, int, int, int]) -> None:
        """Slices i, i + 1 (up to WINDOW_SLICES in all) of the cells box = (x0, x1, y0, y1) (world indices,
        inclusive; widened by a margin) in memory, as (n, x, y) arrays in world axes. Kept while the time and
        every vehicle's stencil stay inside."""
        x0, x1, y0, y1 = box
        w = self._wbox
        n_t, nx, ny = self.t_s.size, self.x_m.size, self.y_m.size
        if (self._w0 >= 0 and self._w0 <= i and min(i + 1, n_t - 1) < self._w0 + self._wu.shape[0]
                and w[0] <= x0 and x1 <= w[1] and w[2] <= y0 and y1 <= w[3]):
            return
        i0 = max(0, min(i, n_t - 2)) if n_t > 1 else 0
        i1 = min(n_t, i0 + WINDOW_SLICES)
        mx, my = max(8, (x1 - x0) // 4), max(8, (y1 - y0) // 4)  # room for the fleet to move before a new read
        x0, x1, y0, y1 = max(0, x0 - mx), min(nx - 1, x1 + mx), max(0, y0 - my), min(ny - 1, y1 + my)
        # the file's own index ranges (an axis stored decreasing is flipped)
        fx = slice(nx - 1 - x1, nx - x0) if self._flip[0] else slice(x0, x1 + 1)
        fy = slice(ny - 1 - y1, ny - y0) if self._flip[1] else slice(y0, y1 + 1)
        u = np.asarray(self._u[i0:i1, fx, fy].values, dtype=float)
        v = np.asarray(self._v[i0:i1, fx, fy].values, dtype=float)
        if self._flip[0]:
            u, v = u[:, ::-1], v[:, ::-1]
        if self._flip[1]:
            u, v = u[:, :, ::-1], v[:, :, ::-1]
        # world frame: x north (the file's v), y east (the file's u); C-ordered, as the C core reads them
        self._w0, self._wu, self._wv = i0, np.ascontiguousarray(v), np.ascontiguousarray(u)
        self._wbox = (x0, x1, y0, y1)
        self.reads += 1

    # ------------------------------------------------------------------ evaluation
    def velocity_world(self, x_m: np.ndarray, y_m: np.ndarray, t_s: float) -> np.ndarray:
        x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        out = np.zeros((x.size, 3))
        ts = self.t_s
        if ts.size == 1:
            i, a = 0, 0.0
        else:
            if not ts[0] <= t_s <= ts[-1]:
                if self.policy == "error":
                    raise OutsideGrid(-1, f"t = {t_s:.3f} s is outside the file's times [{ts[0]:g}, {ts[-1]:g}] s")
                if self.policy == "zero":
                    return out
                t_s = min(max(t_s, ts[0]), ts[-1])
            i = int(min(np.searchsorted(ts, t_s, side="right") - 1, ts.size - 2))
            a = (t_s - ts[i]) / (ts[i + 1] - ts[i])
        gx, gy = self.x_m, self.y_m
        outside = (x < gx[0]) | (x > gx[-1]) | (y < gy[0]) | (y > gy[-1])
        if outside.any() and self.policy == "error":
            j = int(np.argmax(outside))
            raise OutsideGrid(j, f"at ({x[j]:.2f}, {y[j]:.2f}) m is outside the grid (x {gx[0]:g} .. {gx[-1]:g}, "
                                 f"y {gy[0]:g} .. {gy[-1]:g} m)")
        xc, yc = np.clip(x, gx[0], gx[-1]), np.clip(y, gy[0], gy[-1])
        ix = np.clip(np.searchsorted(gx, xc, side="right") - 1, 0, gx.size - 2)
        iy = np.clip(np.searchsorted(gy, yc, side="right") - 1, 0, gy.size - 2)
        fx = (xc - gx[ix]) / (gx[ix + 1] - gx[ix])
        fy = (yc - gy[iy]) / (gy[iy + 1] - gy[iy])
        self._window(i, (int(ix.min()), int(ix.max()) + 1, int(iy.min()), int(iy.max()) + 1))
        j = i - self._w0
        ix, iy = ix - self._wbox[0], iy - self._wbox[2]
        for comp, data in ((0, self._wu), (1, self._wv)):
            val = np.zeros(x.size)
            for dj, wt in ((0, 1.0 - a), (1, a)):
                if wt == 0.0 and dj == 1:
                    continue
                s = data[min(j + dj, data.shape[0] - 1)]
                val += wt * ((1 - fx) * (1 - fy) * s[ix, iy] + fx * (1 - fy) * s[ix + 1, iy]
                             + (1 - fx) * fy * s[ix, iy + 1] + fx * fy * s[ix + 1, iy + 1])
            out[:, comp] = val
        bad = ~np.isfinite(out[:, :2]).all(axis=1)
        if bad.any() and self.policy == "error":
            j = int(np.argmax(bad))
            raise OutsideGrid(j, f"at ({x[j]:.2f}, {y[j]:.2f}) m is next to a masked (NaN) cell of the grid")
        zero = bad | (outside if self.policy == "zero" else np.zeros_like(bad))
        out[zero] = 0.0
        return out


WINDOW_READ_FACTOR = 3.5
"""Peak bytes of the window per byte held: the window held (u and v, float64) while the next is read: each
variable as the file stores it (float32: half), as float64, and its C-ordered copy when an axis is flipped, so
1 + (0.5 + 1 + 1) = 3.5 at most (measured with tracemalloc, a window of 801 x 801 cells read while the last is
held: 2.25 times what is held, 3.0 with a flipped axis)."""


def window_bytes_bound(p: Any) -> float:
    """An upper bound of the memory the window of ``[current]`` p takes at its peak, bytes: WINDOW_SLICES time
    slices of u and v over the box, at most the whole layer (the file's north and east points), as float64,
    times WINDOW_READ_FACTOR; 0 for a file that cannot be read (the run stops on it, naming the key)."""
    try:
        g = GridField(p)
    except ConfigError:
        return 0.0
    try:
        slices, cells = min(WINDOW_SLICES, g.t_s.size), g.x_m.size * g.y_m.size
    finally:
        g.close()
    return WINDOW_READ_FACTOR * 2 * 8 * slices * cells


def _datetime(text: str) -> np.datetime64:
    try:
        return np.datetime64(text, "ns")
    except ValueError:
        raise ConfigError(f"current.start_time: {text!r} is not an ISO 8601 time") from None
