"""The SMAC rover testbed: MuJoCo simulation, terrains, sensors, runner, metrics and CLI."""

import os

# Off-screen rendering on the CPU (Mesa) unless the user chose a backend. It must be set
# before mujoco is first imported, which every rover_sim module does after this line.
os.environ.setdefault("MUJOCO_GL", "egl")
