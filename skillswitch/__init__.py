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


def _enable_compilation_cache() -> None:
    """JAX's persistent compilation cache in ~/.cache/skillswitch/jax (XDG_CACHE_HOME respected), set
    before JAX is first imported: every command compiles the same SAC update and actor, ~20 s of a
    short command's start on this project's 2-core reference machine, ~5 s once cached.  A
    JAX_COMPILATION_CACHE_DIR the user set is kept; SKILLSWITCH_JAX_CACHE=off turns it off."""
    if os.environ.get("SKILLSWITCH_JAX_CACHE", "").lower() == "off" or "JAX_COMPILATION_CACHE_DIR" in os.environ:
        return
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = os.path.join(root, "skillswitch", "jax")
    # the default (1 s) leaves out the many sub-second compiles that together dominate a start
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    if "jax" in sys.modules:   # imported before skillswitch: it has read its environment already
        import jax

        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


def _add_acting_device() -> None:
    """Two XLA CPU devices instead of one, set before JAX is first imported: XLA runs one device's
    computations in order, so a behaviour policy on the second device acts while the first is
    still computing the learner's updates (`learn.train.Learner`).  An XLA_FLAGS device count the
    user set is kept; with JAX imported first there is one device and acting waits its turn."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "jax" not in sys.modules and "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_force_host_platform_device_count=2").strip()


def _one_blas_thread() -> None:
    """One OpenBLAS thread for numpy, set before numpy is first imported: its matrix products here
    are small (a policy's MLP on at most a few hundred robots), and a pool of BLAS threads that
    wakes beside MuJoCo's stepping threads made a composite's MLPs 12x slower in a rollout
    (docs/design.md, "Switch discovery").  An OPENBLAS_NUM_THREADS the user set is kept."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


_one_blas_thread()
_choose_headless_gl()
_enable_compilation_cache()
_add_acting_device()

from skillswitch.registry import ENV_IDS, make, make_vec, register_envs  # noqa: E402  (after the GL choice)

register_envs()

__all__ = ["ENV_IDS", "make", "make_vec", "__version__"]
