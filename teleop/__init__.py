"""teleop: MuJoCo scenes of the three papers, scripted experts, devices, the recorder."""

import os

# Offscreen rendering unless the user chose otherwise; it must be set before mujoco is imported.
os.environ.setdefault("MUJOCO_GL", "egl")
