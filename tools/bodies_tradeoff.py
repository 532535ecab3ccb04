"""The containment-clearance trade-off of the safety filter (docs/bodies.md): scenarios/paper_safe.toml run with
several `[controller.safety] margin_m` values and without the filter; its figure and its table.

    python tools/bodies_tradeoff.py --law cre --duration 4 --margins 0 0.2 0.6 --out docs/img/bodies_tradeoff.png

Prints one row per run (markdown): the margin, the smallest hull clearance, the largest distance to the target
after 2 s, the largest distance to the leaders' hull after 2 s and the command's truncated L2 norm.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")

MARGINS_M = (0.0, 0.1, 0.2, 0.4, 0.6)
AFTER_S = 2.0
"""The steady-state window starts here (the paper run settles by 1.4 s)."""


def run(margin_m: float | None, duration_s: float, law: str) -> dict[str, float]:
    from auv_mujoco.analysis import metrics
    from auv_mujoco.loop.closed_loop import ClosedLoop
    from auv_mujoco.scenario.load import load_scenario
    from controllers.safety import SafetyParams

    sc = load_scenario("paper_safe", controller=law).with_overrides(duration_s=duration_s)
    safety = None if margin_m is None else dataclasses.replace(sc.controller.safety or SafetyParams(), margin_m=margin_m)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, safety=safety))
    a = ClosedLoop(sc).run().arrays
    after = a["t_s"] >= AFTER_S
    tau_n = metrics.norm_per_sample(a["tau"])
    return {
        "min_clearance_m": float(np.min(a["clearance_m"])),
        "target_error_m": float(np.max(metrics.target_error(a["eta"], a["target_eta"])[after])),
        "hull_distance_m": float(np.max(a["hull_distance_m"][after])),
        "tau_l2": metrics.l2_norm(tau_n, a["t_s"]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--law", default="pndsc")
    ap.add_argument("--margins", type=float, nargs="+", default=list(MARGINS_M), help="margin_m values, m")
    ap.add_argument("--out", type=Path, default=Path("docs/img/bodies_tradeoff.png"))
    args = ap.parse_args()
    rows = [(None, run(None, args.duration, args.law))]
    rows += [(m, run(m, args.duration, args.law)) for m in args.margins]
    print("| margin_m | min clearance (m) | max target error after 2 s (m) | max hull distance after 2 s (m) | "
          "tau L2 |")
    print("|---|---|---|---|---|")
    for m, r in rows:
        print(f"| {'no filter' if m is None else f'{m:g}'} | {r['min_clearance_m']:.3f} | {r['target_error_m']:.3f} "
              f"| {r['hull_distance_m']:.3f} | {r['tau_l2']:.4g} |")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ms = [m for m, _ in rows[1:]]
    ax.plot(ms, [r["target_error_m"] for _, r in rows[1:]], "o-", label="max target error after 2 s")
    ax.plot(ms, [r["min_clearance_m"] for _, r in rows[1:]], "s-", label="min hull clearance")
    ax.axhline(rows[0][1]["target_error_m"], color="C0", ls=":", label="target error, no filter")
    ax.axhline(rows[0][1]["min_clearance_m"], color="C1", ls=":", label="clearance, no filter")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("[controller.safety] margin_m (m)")
    ax.set_ylabel("m")
    ax.set_title(f"paper_safe, {args.law.upper()}, {args.duration:g} s: containment error and clearance vs margin")
    ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
