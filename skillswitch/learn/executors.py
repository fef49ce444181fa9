"""Where CMA-ES candidates run: `make_executor("serial" | "process" | "ray")`.

Every executor maps a module-level function over argument tuples in order, with
one `shared` object sent to the workers once per map; the values do not depend
on which executor ran them (each candidate carries its own seed).  `on_result`
sees each value as soon as it is there (a seed study records each finished seed).
"""
from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import pickle
import tempfile
import uuid
from collections.abc import Callable, Sequence
from typing import Any

from skillswitch import runtime
from skillswitch.errors import SkillswitchError

EXECUTORS = ("serial", "process", "ray")


class Executor:
    """`map(fn, list_of_args, shared=None, on_result=None) -> [fn(*args) ...]` in order; `close()` when done.

    With `shared`, each call is `fn(*args, shared)`, and `shared` travels to
    the workers once per `map`, not once per call. `fn` and the arguments must
    pickle for "process" (plain pickle: module-level functions, no lambdas) and
    "ray" (cloudpickle).  `on_result(i, value)` is called in this process as each
    call ends (in the order they end), with `i` its place in `list_of_args`.
    """

    kind = ""

    def map(self, fn: Callable, list_of_args: Sequence[Sequence[Any]], shared: Any = None,
            on_result: Callable[[int, Any], None] | None = None) -> list:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _call(fn, args, has_shared, shared):
    return fn(*args, shared) if has_shared else fn(*args)


class SerialExecutor(Executor):
    kind = "serial"

    def map(self, fn, list_of_args, shared=None, on_result=None):
        results = []
        for i, args in enumerate(list_of_args):
            results.append(_call(fn, tuple(args), shared is not None, shared))
            if on_result is not None:
                on_result(i, results[-1])
        return results


_worker_shared: tuple[str, Any] = ("", None)  # a process worker's cached shared object: (file, value)


def _process_call(fn, args, shared_file):
    global _worker_shared
    if shared_file is None:
        return fn(*args)
    if _worker_shared[0] != shared_file:
        with open(shared_file, "rb") as f:
            _worker_shared = (shared_file, pickle.load(f))
    return fn(*args, _worker_shared[1])


class ProcessExecutor(Executor):
    """Local worker processes (spawn: no forked JAX/MuJoCo state); `shared` goes through a temp file."""

    kind = "process"

    def __init__(self, max_workers: int | None = None):
        if max_workers is not None and not (isinstance(max_workers, int) and max_workers >= 1):
            raise SkillswitchError(f"process executor: max_workers must be an integer >= 1, got {max_workers!r}")
        self._pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=max_workers, mp_context=multiprocessing.get_context("spawn"))

    def map(self, fn, list_of_args, shared=None, on_result=None):
        path = None
        try:
            if shared is not None:
                fd, path = tempfile.mkstemp(prefix=f"skillswitch-shared-{uuid.uuid4().hex}-", suffix=".pkl")
                with os.fdopen(fd, "wb") as f:
                    pickle.dump(shared, f, protocol=pickle.HIGHEST_PROTOCOL)
            futures = [self._pool.submit(_process_call, fn, tuple(args), path) for args in list_of_args]
            if on_result is not None:
                for future in concurrent.futures.as_completed(futures):
                    on_result(futures.index(future), future.result())
            return [f.result() for f in futures]
        finally:
            if path is not None:
                os.unlink(path)

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayExecutor(Executor):
    """Ray tasks on a cluster (`ray_address`) or a local Ray started with `num_cpus`.

    `shared` is `ray.put` once per map; a Ray started here is shut down by `close()`.
    """

    kind = "ray"

    def __init__(self, ray_address: str | None = None, num_cpus: int | None = None,
                 num_cpus_per_task: float = 1):
        try:
            import ray
        except ImportError:
            raise SkillswitchError("the ray executor needs ray: pip install 'skillswitch[ray]'") from None
        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            # a worker on another machine imports skillswitch without an entry point: it gets the settings
            runtime_env = {"env_vars": runtime.worker_environment()}
            if ray_address:
                ray.init(address=ray_address, runtime_env=runtime_env)  # a cluster's resources are its own
            else:
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, runtime_env=runtime_env)
                self._started = True
        self._remote = ray.remote(num_cpus=num_cpus_per_task)(_call)

    def map(self, fn, list_of_args, shared=None, on_result=None):
        # A top-level ObjectRef argument reaches the task as its value.
        ref = None if shared is None else self._ray.put(shared)
        refs = [self._remote.remote(fn, tuple(args), shared is not None, ref) for args in list_of_args]
        if on_result is not None:
            pending = list(refs)
            while pending:
                done, pending = self._ray.wait(pending, num_returns=1)
                on_result(refs.index(done[0]), self._ray.get(done[0]))
        return self._ray.get(refs)

    def close(self):
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False


_EXECUTOR_CLASSES = {"serial": SerialExecutor, "process": ProcessExecutor, "ray": RayExecutor}
_EXECUTOR_OPTIONS = {"serial": (), "process": ("max_workers",), "ray": ("ray_address", "num_cpus", "num_cpus_per_task")}


def executor_options(kind: str, workers: int, ray_address: str = "") -> dict:
    """`make_executor(kind, **...)`'s options for `workers` CPUs: worker processes, or the CPUs of a
    locally started Ray (none for a cluster at `ray_address`, whose resources are its own)."""
    if kind == "process":
        return {"max_workers": workers}
    if kind == "ray":
        return {"ray_address": ray_address or None, "num_cpus": workers}
    return {}


def make_executor(kind: str, **options) -> Executor:
    """An executor: "serial"; "process" (max_workers); "ray" (ray_address, num_cpus, num_cpus_per_task)."""
    if kind not in _EXECUTOR_CLASSES:
        raise SkillswitchError(f"unknown executor {kind!r}; valid executors: {', '.join(EXECUTORS)}")
    unknown = sorted(set(options) - set(_EXECUTOR_OPTIONS[kind]))
    if unknown:
        valid = ", ".join(_EXECUTOR_OPTIONS[kind]) or "none"
        raise SkillswitchError(f"unknown {kind} executor option(s) {', '.join(unknown)}; valid: {valid}")
    return _EXECUTOR_CLASSES[kind](**options)


# ---------------------------------------------------------------------- figure
