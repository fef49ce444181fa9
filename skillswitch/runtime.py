"""Process-wide settings, made by the entry points (`skillswitch.cli.main`, tests/conftest.py), never by
importing the library: a library import must not change the process it is imported into.

Each setting is an environment variable that numpy, MuJoCo or JAX reads once, when first imported, so
`configure()` runs before any of them is: this module imports nothing of theirs.  A value the user set
is kept.
"""
from __future__ import annotations

import ctypes.util
import os
import sys

# the acting device of `learn.loop.Learner`: see `_add_acting_device`
XLA_HOST_DEVICES = 2
# what `configure` sets that a worker process on another machine needs too (not the cache's folder nor
# the GL backend: both are that machine's own)
WORKER_VARIABLES = ("OPENBLAS_NUM_THREADS", "XLA_FLAGS", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS")


def configure() -> None:
    """Make every process-wide setting skillswitch's commands run with (idempotent)."""
    _one_blas_thread()
    _choose_headless_gl()
    _enable_compilation_cache()
    _add_acting_device()
    _compile_at_o1()


def worker_environment() -> dict[str, str]:
    """The WORKER_VARIABLES `configure` gives this process, for a remote worker's environment."""
    configure()
    return {name: os.environ[name] for name in WORKER_VARIABLES if name in os.environ}


def _one_blas_thread() -> None:
    """One OpenBLAS thread for numpy: its matrix products here are small (a policy's MLP on at most a
    few hundred robots), and a pool of BLAS threads that wakes beside MuJoCo's stepping threads made a
    composite's MLPs 12x slower in a rollout (docs/design.md, "Switch discovery")."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _choose_headless_gl() -> None:
    """With no display, MuJoCo's default OpenGL backend (GLFW) cannot render: pick EGL, else OSMesa
    (MuJoCo reads MUJOCO_GL when first imported)."""
    if "MUJOCO_GL" in os.environ or not sys.platform.startswith("linux") \
            or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            return


def _enable_compilation_cache() -> None:
    """JAX's persistent compilation cache in ~/.cache/skillswitch/jax (XDG_CACHE_HOME respected): every
    command compiles the same SAC update and actor, ~20 s of a short command's start on this project's
    2-core reference machine, ~5 s once cached.  SKILLSWITCH_JAX_CACHE=off turns it off."""
    if os.environ.get("SKILLSWITCH_JAX_CACHE", "").lower() == "off" or "JAX_COMPILATION_CACHE_DIR" in os.environ:
        return
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = os.path.join(root, "skillswitch", "jax")
    # the default (1 s) leaves out the many sub-second compiles that together dominate a start
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    if "jax" in sys.modules:   # imported already: it has read its environment
        import jax

        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


def _add_acting_device() -> None:
    """Two XLA CPU devices instead of one: XLA runs one device's computations in order, so a behaviour
    policy on the second device acts while the first is still computing the learner's updates
    (`learn.loop.Learner`).  With JAX imported first there is one device and acting waits its turn."""
    _add_xla_flag("xla_force_host_platform_device_count", XLA_HOST_DEVICES)


def _compile_at_o1() -> None:
    """XLA's LLVM backend at -O1 rather than its default: the SAC update at 256x256, batch 128 runs as
    fast (its matmuls are library calls; 600 updates in 2.3-3.2 s either way), compiles 12% faster,
    and the actor 3x faster; at the tests' 32x32 an update compiles 35% faster (docs/experiments.md,
    "The test suite's cold start").  A user's XLA_FLAGS that sets the level is kept."""
    _add_xla_flag("xla_backend_optimization_level", 1)


def _add_xla_flag(name: str, value) -> None:
    """--name=value appended to XLA_FLAGS, unless the user's flags name it or JAX, imported already, has
    read them."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "jax" not in sys.modules and name not in flags:
        os.environ["XLA_FLAGS"] = (flags + f" --{name}={value}").strip()
