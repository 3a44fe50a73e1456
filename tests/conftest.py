import os

# Off-screen rendering on the CPU for every test that renders.
os.environ.setdefault("MUJOCO_GL", "egl")
