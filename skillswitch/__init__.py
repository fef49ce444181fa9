"""skillswitch: agile multi-skill locomotion for a simulated Unitree A1.

    env = skillswitch.make("trot", friction=0.7)                 # a gymnasium.Env
    env = skillswitch.make("trot", policy="policies/trot")       # the env that policy was trained in
    vec = skillswitch.make_vec("bound", num_envs=16)             # a gymnasium VectorEnv
    skillswitch.register_envs()                                  # the gymnasium ids (make and make_vec register them too)
    env = gymnasium.make("skillswitch/Trot-v0")

Importing the package imports neither numpy, MuJoCo nor JAX and changes nothing in the process: the
envs load on first use, so that an entry point can make its process-wide settings first
(`skillswitch.runtime.configure`, which `skillswitch.cli.main` calls).
"""
from __future__ import annotations

__version__ = "0.1.0"

_ENV_API = ("ENV_IDS", "make", "make_vec", "register_envs")


def __getattr__(name: str):
    if name not in _ENV_API:
        raise AttributeError(f"module 'skillswitch' has no attribute {name!r}")
    from skillswitch import registry

    registry.register_envs()
    return getattr(registry, name)


__all__ = [*_ENV_API, "__version__"]
