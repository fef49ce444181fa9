"""Ring replay buffer in numpy, with reward components kept for relabelling.

Besides the SAC fields (obs, action, reward, next_obs, terminated) every
transition stores its named reward components (one float32 row, columns in
`component_names` order; `named_components` reads a sampled batch's back by
name), so rewards can be recomputed later with other weights or thresholds
(CMA-ES relabelling), and any number of named float32 extras: scalars (e.g. the
goal distance) or fixed-shape rows (`extra_shapes`, e.g. the composite's experts'
outputs).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from skillswitch.errors import SkillswitchError

CORE_FIELDS = ("obs", "action", "reward", "next_obs", "terminated")


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions; the oldest are overwritten first."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int,
                 component_names: Sequence[str] = (), extra_names: Sequence[str] = (),
                 extra_shapes: Mapping[str, tuple[int, ...]] | None = None,
                 derive: Callable[[Mapping[str, np.ndarray]], Mapping[str, np.ndarray]] | None = None,
                 derived_names: Sequence[str] = ()):
        """`extra_shapes`: the per-transition shape of each extra that is not a scalar.
        `derived_names`: extras that are a function of the others (`derive(columns) -> {name: array}`,
        e.g. frozen networks' outputs on the observations): `state_dict` leaves them out and
        `load_state_dict` computes them again, so a checkpoint does not carry them."""
        if not 1 <= capacity <= 10_000_000:
            raise SkillswitchError(f"replay capacity must be in [1, 1e7], got {capacity}")
        names = [*CORE_FIELDS, "reward_components", *extra_names]
        if len(set(names)) != len(names):
            raise SkillswitchError(
                f"replay extra field names must be unique and not one of {names[:6]}, "
                f"got {list(extra_names)}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.component_names = tuple(component_names)
        self.extra_names = tuple(extra_names)
        self.extra_shapes = {name: tuple(int(n) for n in shape) for name, shape in (extra_shapes or {}).items()}
        if set(self.extra_shapes) - set(self.extra_names):
            raise SkillswitchError(f"replay extra_shapes names {sorted(set(self.extra_shapes) - set(self.extra_names))}, "
                                   f"which are not among the extras {list(self.extra_names)}")
        self.derived_names = tuple(derived_names)
        if set(self.derived_names) - set(self.extra_names) or (self.derived_names and derive is None):
            raise SkillswitchError(f"replay derived_names {list(self.derived_names)} must be extras and need `derive`")
        self._derive = derive
        # np.zeros maps pages lazily: a 1e6 buffer costs memory only as it fills.
        self._shapes = {"obs": (obs_dim,), "action": (act_dim,), "reward": (),
                        "next_obs": (obs_dim,), "terminated": (),
                        "reward_components": (len(self.component_names),),
                        **{name: self.extra_shapes.get(name, ()) for name in self.extra_names}}
        self._data = {name: np.zeros((self.capacity, *shape), np.float32)
                      for name, shape in self._shapes.items()}
        self._ptr = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add_batch(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
                  next_obs: np.ndarray, terminated: np.ndarray,
                  reward_components: Mapping[str, np.ndarray] | None = None, **extras: np.ndarray) -> None:
        """Append N transitions (leading axis N), e.g. one step of N vectorized envs.

        `terminated` is true only for real episode ends, not time-limit
        truncations. `reward_components` maps each of `component_names` to
        shape (N,) and may be omitted only when the buffer has none; every
        extra named at construction must be given, shape (N, *its extra_shapes entry).
        """
        if set(extras) != set(self.extra_names):
            raise SkillswitchError(
                f"replay extras must be exactly {list(self.extra_names)}, got {sorted(extras)}")
        if set(reward_components or ()) != set(self.component_names):
            raise SkillswitchError(f"replay reward components must be exactly {list(self.component_names)}, "
                                   f"got {sorted(reward_components or ())}")
        reward_components = self._stack(reward_components or {}, len(reward))
        columns = {"obs": obs, "action": action, "reward": reward, "next_obs": next_obs,
                   "terminated": terminated, "reward_components": reward_components, **extras}
        n = len(reward)
        arrays = {}
        for name, value in columns.items():
            array = np.asarray(value, np.float32)
            if array.shape != (n, *self._shapes[name]):
                raise SkillswitchError(f"replay field {name!r} has shape {array.shape}, "
                                       f"expected {(n, *self._shapes[name])}")
            # More than a buffer's worth: only the newest `capacity` survive anyway.
            arrays[name] = array[-self.capacity:]
        n = min(n, self.capacity)
        index = (self._ptr + np.arange(n)) % self.capacity
        for name, array in arrays.items():
            self._data[name][index] = array
        self._ptr = (self._ptr + n) % self.capacity
        self._size = min(self._size + n, self.capacity)

    def _stack(self, components: Mapping[str, np.ndarray], n: int) -> np.ndarray:
        if not self.component_names:
            return np.zeros((n, 0), np.float32)
        return np.stack([np.asarray(components[name], np.float32) for name in self.component_names], axis=-1)

    def sample(self, rng: np.random.Generator, batch_size: int, n_batches: int = 1) -> dict[str, np.ndarray]:
        """Uniformly sampled transitions (with replacement), each field shaped (n_batches, batch_size, ...).
        Feed the result to `skillswitch.learn.sac.update_many`.
        """
        if self._size == 0:
            raise SkillswitchError("cannot sample from an empty replay buffer")
        index = rng.integers(0, self._size, size=(n_batches, batch_size))
        return {name: array[index] for name, array in self._data.items()}

    def _oldest_row(self) -> int:
        return self._ptr if self._size == self.capacity else 0

    def _chronological(self) -> np.ndarray:
        """Row indices of the stored transitions, oldest first."""
        return (self._oldest_row() + np.arange(self._size)) % self.capacity

    def state_dict(self) -> dict[str, np.ndarray]:
        """The filled part, oldest first, plus the layout and the write position;
        save it with `np.savez`."""
        index = self._chronological()
        state = {name: array[index] for name, array in self._data.items() if name not in self.derived_names}
        state["layout"] = np.asarray(json.dumps(self._layout()))
        state["position"] = np.asarray([self._ptr, self.capacity])
        return state

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Replace the contents with a `state_dict()` from a buffer of the same layout.

        The capacity may differ; if the saved transitions do not fit, the
        newest `capacity` are kept.
        """
        if "layout" not in state:
            raise SkillswitchError("not a replay buffer state: no 'layout' entry")
        saved = json.loads(str(state["layout"]))
        if saved != self._layout():
            raise SkillswitchError(
                f"replay buffer layout differs: saved {saved}, this buffer {self._layout()}")
        if self.derived_names:
            state = {**state, **{name: np.asarray(v, np.float32) for name, v in self._derive(state).items()}}
        ptr, capacity = (int(v) for v in state["position"]) if "position" in state else (0, -1)
        size = len(state["reward"])
        if capacity == self.capacity and size == capacity:
            # a wrapped buffer goes back to the same rows, so sampling after a
            # resume draws exactly the transitions an uninterrupted run would
            rows = (ptr + np.arange(size)) % capacity
            for name in self._data:
                self._data[name][rows] = state[name]
            self._ptr, self._size = ptr, size
            return
        self._ptr = 0
        self._size = 0
        saved = {name: state[name] for name in self._data}
        saved["reward_components"] = named_components(saved["reward_components"], self.component_names)
        self.add_batch(**saved)

    def _layout(self) -> dict:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "component_names": list(self.component_names),
                "extra_names": list(self.extra_names),
                **({"derived_names": list(self.derived_names)} if self.derived_names else {}),
                **({"extra_shapes": {k: list(v) for k, v in self.extra_shapes.items()}} if self.extra_shapes else {})}


def named_components(columns: np.ndarray, names: Sequence[str]) -> dict[str, np.ndarray]:
    """A sampled batch's "reward_components" (..., len(names)) back as {name: (...)}."""
    columns = np.asarray(columns)
    if columns.shape[-1] != len(names):
        raise SkillswitchError(f"reward components have {columns.shape[-1]} columns for the names {list(names)}")
    return {name: columns[..., k] for k, name in enumerate(names)}
