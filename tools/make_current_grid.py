"""Write a CF NetCDF file of currents sampled from an analytic field, for ``[current] kind = "grid"``.

    python tools/make_current_grid.py scenarios/data/eddy_grid.nc            # the shipped file
    python tools/make_current_grid.py /tmp/big.nc --size-gb 1.0              # a large file (memory test)

The field is the Lamb-Oseen eddy of scenarios/paper_eddy.toml (auv_mujoco.world.current_fields.vortex_world),
sampled on a rectilinear grid: longitude/latitude about ``--origin`` (the default) or local metres (``--metres``),
at ``--times`` slices ``--dt`` apart, two depth layers (0 m: the eddy; 10 m: half of it). The variables are
``uo`` (eastward) and ``vo`` (northward) in m s-1, float32, as an ocean model writes them; the file is written
one time slice at a time (h5netcdf), so a large file needs no more memory than one slice.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from auv_mujoco.world.current_fields import vortex_params, vortex_world
from auv_mujoco.world.current_grid import EARTH_RADIUS_M

EDDY = {"centre_m": (28.0, -2.0), "circulation_m2ps": 20.0, "core_radius_m": 6.0, "drift_mps": (0.0, 0.05)}
"""The eddy of scenarios/paper_eddy.toml."""


def write(path: Path, *, x_m: np.ndarray, y_m: np.ndarray, t_s: np.ndarray, origin_deg: tuple[float, float] | None,
          eddy: dict | None = None, start: str = "2026-06-01T00:00:00") -> None:
    """Sample the eddy at the grid (x north, y east, m) and times, and write it as CF NetCDF (h5netcdf)."""
    import h5netcdf

    p = vortex_params(**(eddy or EDDY))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with h5netcdf.File(tmp, "w") as f:
        f.dimensions = {"time": t_s.size, "depth": 2, "lat" if origin_deg else "y": x_m.size,
                        "lon" if origin_deg else "x": y_m.size}
        tv = f.create_variable("time", ("time",), "f8")
        tv[:] = t_s
        tv.attrs.update(units=f"seconds since {start}", standard_name="time", axis="T", calendar="standard")
        dv = f.create_variable("depth", ("depth",), "f8")
        dv[:] = [0.0, 10.0]
        dv.attrs.update(units="m", standard_name="depth", positive="down", axis="Z")
        if origin_deg:
            lat0, lon0 = (math.radians(a) for a in origin_deg)
            north = f.create_variable("lat", ("lat",), "f8")
            north[:] = np.degrees(lat0 + x_m / EARTH_RADIUS_M)
            north.attrs.update(units="degrees_north", standard_name="latitude", axis="Y")
            east = f.create_variable("lon", ("lon",), "f8")
            east[:] = np.degrees(lon0 + y_m / (EARTH_RADIUS_M * math.cos(lat0)))
            east.attrs.update(units="degrees_east", standard_name="longitude", axis="X")
            dims = ("time", "depth", "lat", "lon")
        else:
            north = f.create_variable("y", ("y",), "f8")
            north[:] = x_m
            north.attrs.update(units="m", standard_name="projection_y_coordinate", axis="Y")
            east = f.create_variable("x", ("x",), "f8")
            east[:] = y_m
            east.attrs.update(units="m", standard_name="projection_x_coordinate", axis="X")
            dims = ("time", "depth", "y", "x")
        chunks = (1, 1, x_m.size, y_m.size)
        uo = f.create_variable("uo", dims, "f4", chunks=chunks)
        vo = f.create_variable("vo", dims, "f4", chunks=chunks)
        uo.attrs.update(units="m s-1", standard_name="eastward_sea_water_velocity")
        vo.attrs.update(units="m s-1", standard_name="northward_sea_water_velocity")
        gx, gy = np.meshgrid(x_m, y_m, indexing="ij")
        for k, t in enumerate(t_s):
            v = vortex_world(gx.ravel(), gy.ravel(), float(t), p).reshape(x_m.size, y_m.size, 3)
            for layer, scale in ((0, 1.0), (1, 0.5)):
                uo[k, layer] = (scale * v[..., 1]).astype(np.float32)  # eastward = world y
                vo[k, layer] = (scale * v[..., 0]).astype(np.float32)  # northward = world x
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--metres", action="store_true", help="local x/y in metres instead of longitude/latitude")
    ap.add_argument("--origin", type=float, nargs=2, default=(43.0, 5.0), metavar=("LAT", "LON"))
    ap.add_argument("--spacing-m", type=float, default=1.0)
    ap.add_argument("--times", type=int, default=11)
    ap.add_argument("--dt", type=float, default=10.0, help="seconds between time slices")
    ap.add_argument("--size-gb", type=float, default=0.0,
                    help="instead: a square grid with this many GB of uo and vo over --times slices")
    args = ap.parse_args(argv)
    if args.size_gb > 0:
        n = int(math.sqrt(args.size_gb * 1e9 / (2 * 2 * 4 * args.times)))  # 2 variables, 2 layers, float32
        x_m = np.linspace(-20.0, 80.0, n)
        y_m = np.linspace(-30.0, 30.0, n)
    else:
        x_m = np.arange(-12.0, 70.0 + 1e-9, args.spacing_m)  # the paper fleet's 80 s, with margin
        y_m = np.arange(-16.0, 16.0 + 1e-9, args.spacing_m)
    t_s = np.arange(args.times) * args.dt
    write(args.out, x_m=x_m, y_m=y_m, t_s=t_s, origin_deg=None if args.metres else tuple(args.origin))
    print(f"{args.out}: {x_m.size} x {y_m.size} points, {t_s.size} times, {args.out.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
