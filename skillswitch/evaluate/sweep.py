"""`skillswitch sweep-thresholds`: the switch-distance objective landscape of a composite.

Every cell (x1, x2) runs the same episodes (one seed: the same goals and starts
whatever the thresholds) with a gating network that observes its thresholds,
told the cell's.  Per cell: the objective's per-episode mean, the standard error
of the per-episode difference to a reference cell (paired: the episodes are
shared, so most of their variance cancels), the goal reach and fall rates, and
how closely the gating follows the cell's thresholds (`band_follow`: the
fraction of each band's steps whose largest gating weight is that band's
expert, trot near, bound mid, gallop far; upright steps away from the goal).
Each cell also carries the per-episode mean of every objective (`objectives`),
so one sweep shows what each would choose.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.tasks.goal import EXPERTS, SWITCH_PATTERNS
from skillswitch.tasks.objectives import objective as objective_named

DEFAULT_OBJECTIVE = "r_g"   # for a composite whose multiskill.json names none


def policy_objective(policy) -> str:
    """The objective `policy`'s switch distances were searched for (its multiskill.json's)."""
    return policy.metadata.get("objective") or DEFAULT_OBJECTIVE


def grid_pairs(x1: tuple[float, float, int], x2: tuple[float, float, int]) -> list[tuple[float, float]]:
    """The (x1, x2) of an x1 x x2 grid, each axis (start, stop, count) inclusive, with x1 < x2."""
    return [(float(a), float(b)) for a in np.linspace(*x1) for b in np.linspace(*x2) if a < b]


def _cell(x1: float, x2: float, shared: tuple) -> dict:
    """One cell's per-episode values: the objective, reached, fell, and band-follow counts."""
    from skillswitch.evaluate.multiskill import (BANDS, evaluation_goal_config, goal_batch, goal_reach,
                                                 leading_fractions, step_contexts)
    from skillswitch.policies.multiskill import load_multiskill

    path, objective, episodes, seed = shared
    policy = load_multiskill(path)
    config = evaluation_goal_config(policy, x1=x1, x2=x2)
    rollout, values = goal_batch(policy, config, episodes, seed)
    context, falls = step_contexts(rollout, x1, x2)
    follow = {}
    for b, (band, pattern) in enumerate(zip(BANDS, SWITCH_PATTERNS)):
        led = leading_fractions(rollout.weights, context == b)
        follow[band] = None if led is None else float(led[EXPERTS.index(pattern)])
    return {"values": values[objective].tolist(), "means": {k: float(v.mean()) for k, v in values.items()},
            "reached": goal_reach(rollout)[0].tolist(), "fell": [len(robot) > 0 for robot in falls],
            "band_follow": follow}


def sweep_thresholds(policy_dir: str | Path, pairs: list[tuple[float, float]], episodes: int, seed: int,
                     objective: str | None = None, reference: tuple[float, float] | None = None,
                     executor=None, in_flight: int = 1, progress_bar: bool = True) -> dict:
    """The landscape over `pairs` (see the module doc); `reference` must be one of them (default
    the first).  Cells run through `executor` (`learn.executors`, default serial), `in_flight`
    at a time (the progress bar moves between batches)."""
    from skillswitch.learn.executors import SerialExecutor
    from skillswitch.policies.multiskill import load_multiskill

    policy = load_multiskill(policy_dir)
    if not policy.observes_thresholds:
        raise SkillswitchError(f"{policy.path}: its gating network does not observe the switch distances "
                               "(trained without goal.observe_thresholds): every cell would run the same episodes")
    objective = objective or policy_objective(policy)
    spec = objective_named(objective)
    if not pairs:
        raise SkillswitchError("sweep-thresholds: no (x1, x2) with x1 < x2 to evaluate")
    limit = policy.metadata.get("goal_config", {}).get("goal_distance_max", 15.0)
    for x1, x2 in pairs:
        if not (math.isfinite(x1) and math.isfinite(x2) and 0 <= x1 < x2 <= limit):
            raise SkillswitchError(f"sweep-thresholds: ({x1:g}, {x2:g}) needs 0 <= x1 < x2 <= {limit:g}")
    reference = tuple(pairs[0]) if reference is None else tuple(reference)
    if reference not in [tuple(p) for p in pairs]:
        raise SkillswitchError(f"sweep-thresholds: the reference {reference} is not one of the cells")
    executor = executor or SerialExecutor()
    shared = (str(policy.path), objective, int(episodes), int(seed))
    from tqdm import tqdm

    results = []
    chunk = max(1, int(in_flight))
    with tqdm(total=len(pairs), desc="sweep", unit="cell", disable=not progress_bar) as bar:
        for start in range(0, len(pairs), chunk):
            results += executor.map(_cell, pairs[start:start + chunk], shared=shared)
            bar.update(len(pairs[start:start + chunk]))
    ref = np.asarray(results[[tuple(p) for p in pairs].index(reference)]["values"])
    cells = []
    for (x1, x2), r in zip(pairs, results):
        values = np.asarray(r["values"])
        diff = values - ref
        cells.append({"x1": x1, "x2": x2, "mean": float(values.mean()),
                      "paired_se": float(diff.std(ddof=1) / math.sqrt(len(diff))) if len(diff) > 1 else None,
                      "goal_reach_rate": float(np.mean(r["reached"])), "fall_rate": float(np.mean(r["fell"])),
                      "band_follow": r["band_follow"], "objectives": r["means"]})
    return {"objective": objective, "higher_is_better": spec.higher_is_better, "episodes": int(episodes),
            "seed": int(seed), "reference": list(reference), "cells": cells}


def discover_thresholds(policy_dir: str | Path, config, out: str | Path, executor=None,
                        progress_bar: bool = True) -> dict:
    """CMA-ES over (x1, x2) for a trained composite that observes its thresholds, the policy fixed
    (`learn.switching.search_policy`: at most `config.generations` generations, fewer once converged).
    Writes `out/cma_history.json` after every generation and `out/cma_es.png`; resumes from that
    history if present.  Returns the last record."""
    from skillswitch.evaluate.figures import plot_history
    from skillswitch.learn.switching import HISTORY_FILE, search_policy

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    search = search_policy(policy_dir, config, out / HISTORY_FILE, executor, progress_bar)
    plot_history(out / HISTORY_FILE, out / "cma_es.png")
    return search.history[-1]


def cma_path(policy_dir: str | Path) -> list[tuple[float, float]] | None:
    """The search's start (the run's config.yaml `switch.x0`, if the folder has it) and the (x1, x2)
    training used after each CMA-ES generation, from the folder's cma_history.json."""
    from skillswitch.config import load_yaml

    path = Path(policy_dir) / "cma_history.json"
    if not path.is_file():
        return None
    try:
        steps = [(float(r["x1"]), float(r["x2"])) for r in json.loads(path.read_text())["generations"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise SkillswitchError(f"{path} is not a CMA-ES history: {exc}") from None
    config = Path(policy_dir) / "config.yaml"
    x0 = load_yaml(config).get("switch", {}).get("x0") if config.is_file() else None
    return ([tuple(float(v) for v in x0)] if x0 else []) + steps


def landscape_figure(result: dict, png: str | Path, path: list[tuple[float, float]] | None = None) -> Path:
    """A heatmap of the cells' means over (x1, x2) (each cell a square, marked with its mean),
    the reference ringed, and the CMA-ES path (`cma_path`) drawn over it."""
    from skillswitch.evaluate.figures import _pyplot, save_figure

    plt = _pyplot()
    cells = result["cells"]
    xs, ys = sorted({c["x1"] for c in cells}), sorted({c["x2"] for c in cells})
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    means = np.array([c["mean"] for c in cells])
    cmap = "viridis" if result["higher_is_better"] else "viridis_r"
    if {(c["x1"], c["x2"]) for c in cells} == {(a, b) for a in xs for b in ys if a < b}:   # a grid: squares
        grid = np.full((len(ys), len(xs)), np.nan)
        for c in cells:
            grid[ys.index(c["x2"]), xs.index(c["x1"])] = c["mean"]
        edges = lambda v: np.concatenate(([v[0] - 0.5 * (v[1] - v[0]) if len(v) > 1 else v[0] - 0.5],
                                          0.5 * (np.asarray(v[1:]) + np.asarray(v[:-1])),
                                          [v[-1] + 0.5 * (v[-1] - v[-2]) if len(v) > 1 else v[-1] + 0.5]))
        mesh = ax.pcolormesh(edges(xs), edges(ys), np.ma.masked_invalid(grid), cmap=cmap, shading="flat")
    else:
        mesh = ax.scatter([c["x1"] for c in cells], [c["x2"] for c in cells], c=means, cmap=cmap, s=160)
    fig.colorbar(mesh, ax=ax, label=f"{result['objective']} per episode ({'higher' if result['higher_is_better'] else 'lower'} is better)")
    for c in cells:
        ax.annotate(f"{c['mean']:.1f}", (c["x1"], c["x2"]), ha="center", va="center", fontsize=7,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "alpha": 0.6, "lw": 0})
    rx, ry = result["reference"]
    ax.scatter([rx], [ry], s=260, facecolors="none", edgecolors="red", linewidths=1.5, label="reference")
    if path:
        px, py = zip(*path)
        ax.plot(px, py, "-", color="crimson", lw=1.0, alpha=0.8)
        ax.scatter(px, py, s=10, color="crimson")
        ax.scatter([px[0]], [py[0]], marker="s", s=60, color="tab:red", label="CMA-ES start")
        ax.scatter([px[-1]], [py[-1]], marker="*", s=180, color="gold", edgecolors="black", label="CMA-ES, last")
    ax.set_xlabel("x1: trot -> bound, m")
    ax.set_ylabel("x2: bound -> gallop, m")
    ax.set_title(f"{len(cells)} cells x {result['episodes']} episodes, seed {result['seed']}")
    ax.legend(loc="upper left", fontsize=8)
    return save_figure(fig, png)


LANDSCAPE_GRID = ((0.5, 4.0, 5), (3.0, 12.0, 5))   # x1 and x2 axes (start, stop, count) a shipped landscape covers


def write_landscape(policy_dir: str | Path, out: str | Path, pairs: list[tuple[float, float]], episodes: int,
                    seed: int, objective: str | None = None, reference: tuple[float, float] | None = None,
                    executor=None, in_flight: int = 1, progress_bar: bool = True) -> dict:
    """`sweep_thresholds` over `pairs`, written to out/sweep.json with its heatmap out/landscape.png
    (the policy folder's CMA-ES path drawn on it).  Returns the sweep."""
    from skillswitch import jsonio
    from skillswitch.npzio import write_text_atomic

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = sweep_thresholds(policy_dir, pairs, episodes, seed, objective, reference, executor, in_flight,
                              progress_bar)
    write_text_atomic(out / "sweep.json", jsonio.dumps(result, indent=1) + "\n")
    landscape_figure(result, out / "landscape.png", cma_path(policy_dir))
    return result


def ship_landscape(policy_dir: str | Path, episodes: int, seed: int, executor=None, in_flight: int = 1,
                   progress_bar: bool = True) -> dict:
    """The shipped composite's own landscape, into its folder: its objective over the search's start
    (the reference), its switch distances and the LANDSCAPE_GRID, every cell on the same episodes."""
    from skillswitch.policies.multiskill import load_multiskill

    path = cma_path(policy_dir)
    meta = load_multiskill(policy_dir).metadata
    start = path[0] if path else (2.0, 5.0)
    found = (float(meta["x1"]), float(meta["x2"]))
    pairs = list(dict.fromkeys([tuple(start), found, *grid_pairs(*LANDSCAPE_GRID)]))
    return write_landscape(policy_dir, policy_dir, pairs, episodes, seed, reference=tuple(start), executor=executor,
                           in_flight=in_flight, progress_bar=progress_bar)


def parse_pairs(text: str) -> list[tuple[float, float]]:
    """--pairs "x1,x2;x1,x2;..." as a list."""
    try:
        pairs = [tuple(float(v) for v in item.split(",")) for item in text.split(";") if item.strip()]
    except ValueError:
        raise SkillswitchError(f"--pairs {text!r}: expected \"x1,x2;x1,x2;...\" with numbers") from None
    if not pairs or any(len(p) != 2 for p in pairs):
        raise SkillswitchError(f"--pairs {text!r}: expected \"x1,x2;x1,x2;...\"")
    return pairs


def parse_axis(text: str, name: str) -> tuple[float, float, int]:
    """--x1 A:B:N as (A, B, N)."""
    parts = text.split(":")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise SkillswitchError(f"--{name} {text!r}: expected START:STOP:COUNT, e.g. 0.5:4:5") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi and n >= 1):
        raise SkillswitchError(f"--{name} {text!r}: needs finite START <= STOP and COUNT >= 1")
    return lo, hi, n


__all__ = ["LANDSCAPE_GRID", "cma_path", "grid_pairs", "landscape_figure", "parse_axis", "parse_pairs",
           "policy_objective", "ship_landscape", "sweep_thresholds", "write_landscape"]
