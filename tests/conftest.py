import os

os.environ.setdefault("MUJOCO_GL", "disable")  # before anything imports dm_control
