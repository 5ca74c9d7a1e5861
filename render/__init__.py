"""Pictures and videos of runs (trussim.render).

MuJoCo reads MUJOCO_GL once, when it is first imported; offscreen rendering here needs EGL
(headless), so it is the default unless the user chose another backend.
"""

import os
import sys

#: The backend MuJoCo will use, or None where it was imported before MUJOCO_GL was set
#: (then it fell back to GLFW, which needs a display).
GL_BACKEND: str | None = (os.environ.get("MUJOCO_GL") if "mujoco" in sys.modules
                          else os.environ.setdefault("MUJOCO_GL", "egl"))
