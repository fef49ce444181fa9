"""skillswitch: agile multi-skill locomotion for a simulated Unitree A1.

    env = skillswitch.make("trot", friction=0.7)                 # a gymnasium.Env
    env = skillswitch.make("trot", policy="policies/trot")       # the env that policy was trained in
    vec = skillswitch.make_vec("bound", num_envs=16)             # a gymnasium VectorEnv
    env = gymnasium.make("skillswitch/Trot-v0")                  # ids registered on import
"""
from __future__ import annotations

import os
import sys

__version__ = "0.1.0"


def _choose_headless_gl() -> None:
    """With no display, MuJoCo's default OpenGL backend (GLFW) cannot render: pick EGL, else
    OSMesa, before MuJoCo is first imported (it reads MUJOCO_GL then).  A MUJOCO_GL the user
    set is kept."""
    import ctypes.util

    if "MUJOCO_GL" in os.environ or not sys.platform.startswith("linux") \
            or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            return


_choose_headless_gl()

from skillswitch.registry import ENV_IDS, make, make_vec, register_envs  # noqa: E402  (after the GL choice)

register_envs()

__all__ = ["ENV_IDS", "make", "make_vec", "__version__"]
