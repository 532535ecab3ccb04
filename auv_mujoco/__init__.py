"""auv-mujoco: a MuJoCo testbed for containment control of networked AUVs.

Importing the package sets ``MUJOCO_GL=disable`` unless the caller chose a backend, so that importing
dm_control never touches a display (headless by default).
"""

import os

os.environ.setdefault("MUJOCO_GL", "disable")

__version__ = "0.1.0"
