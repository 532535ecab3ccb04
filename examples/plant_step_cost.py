"""Cost of one Plant.step (5 AUVs, RK4 at 1 ms, eq. (3) forces at the 4 stages) called from Python, next to a
bare mj_step of the same scene. Compare the two force callbacks:

    AUV_MUJOCO_NATIVE=0 python examples/plant_step_cost.py    # Python callback
    python examples/plant_step_cost.py                        # native C callback

(`auv-mujoco bench` gives the split inside the closed loop.)
"""

import time, numpy as np, mujoco
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.params import VehicleParams
s = build_scene([f"F{i}" for i in range(1, 6)], ["L1", "L2", "L3"])
p = Plant(s, [VehicleParams()] * 5)
p.reset(np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((3, 3)))
tau = np.tile([150.0, 40.0, 10.0], (5, 1)); w = np.zeros((5, 3))
best = []
for rep in range(5):
    t = time.perf_counter()
    for k in range(20000): p.step(tau, w)
    best.append((time.perf_counter() - t) / 20000 * 1e6)
d = mujoco.MjData(s.model); bare = []
for rep in range(5):
    t = time.perf_counter(); mujoco.mj_step(s.model, d, 20000); bare.append((time.perf_counter() - t) / 20000 * 1e6)
print(f"Plant.step (5 AUVs, RK4 1 ms, forces at 4 stages): best {min(best):.1f} us/step, median {np.median(best):.1f}; bare mj_step {min(bare):.1f} us")
