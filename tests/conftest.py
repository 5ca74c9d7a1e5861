"""Test-wide settings that must precede any import of mujoco."""

import os

# rendering tests need EGL, and MuJoCo reads MUJOCO_GL once, when it is first imported
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
