"""`skillswitch energetics`: each gait's cost of transport against speed, and where the composite switches.

Hoyt and Taylor (1981) found that horses choose, at each speed, the gait with
the least energy per distance, and switch where the gaits' cost-of-transport
curves cross.  Our experts are each trained for one speed, so a gait's curve is
measured over the speeds its episodes pass through: deterministic episodes of
the expert from a standing start (the acceleration covers the slow end) and
under random pushes, cut into windows of `window_s`; per window the mean speed
(path length / time) and the mechanical cost of transport (joint work /
(m g path)).  Windows are binned by speed; a bin's value is the median of its
windows, kept where it has at least `MIN_WINDOWS` of them.

The composite's side: its forward speed against the distance to the goal
(binned by distance), so a switch distance can be read as the speed the robot
runs at when it switches, to set against the crossings of the curves.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import GRAVITY

GAITS = ("trot", "pace", "bound", "gallop")
SWITCH_PAIRS = (("trot", "bound"), ("bound", "gallop"))   # the near/mid and mid/far switches
MIN_WINDOWS = 5
SPEED_BIN = 0.1          # m/s
DISTANCE_BIN = 0.5       # m
PUSHES_N = (0.0, 50.0)   # each gait runs half its episodes calm, half pushed


def gait_windows(policy_dir: Path, skill: str, episodes: int, seed: int, window_s: float = 1.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(speed m/s, cost of transport) of every window of `episodes` episodes of the expert."""
    from skillswitch.evaluate.rollout import DT, evaluation_config, run_episodes
    from skillswitch.policies.saved import load_policy

    policy = load_policy(policy_dir / skill)
    w = max(1, int(round(window_s / DT)))
    speeds, cots = [], []
    for k, push in enumerate(PUSHES_N):
        n = max(1, episodes // len(PUSHES_N))
        r = run_episodes(evaluation_config(policy, skill, push=push), policy.act, n, seed + k)
        step = np.linalg.norm(np.diff(r.base_xy, axis=0), axis=2)          # (T, N) path per step
        for start in range(0, len(step) - w + 1, w):
            alive = r.alive[start:start + w].all(axis=0)
            path = step[start:start + w].sum(axis=0)
            work = r.power[start:start + w].sum(axis=0) * DT
            ok = alive & (path > 0.05 * window_s)     # a window that goes somewhere
            speeds += (path[ok] / (w * DT)).tolist()
            cots += (work[ok] / (r.mass * GRAVITY * path[ok])).tolist()
    return np.array(speeds), np.array(cots)


def curve(speeds: np.ndarray, cots: np.ndarray) -> list[dict]:
    """Median cost of transport per SPEED_BIN bin with at least MIN_WINDOWS windows."""
    out = []
    if len(speeds) == 0:
        return out
    bins = np.floor(speeds / SPEED_BIN).astype(int)
    for b in np.unique(bins):
        mask = bins == b
        if mask.sum() >= MIN_WINDOWS:
            out.append({"speed": float((b + 0.5) * SPEED_BIN), "cot": float(np.median(cots[mask])),
                        "windows": int(mask.sum())})
    return out


def crossings(a: list[dict], b: list[dict]) -> dict:
    """Where curve b becomes cheaper than curve a, over the speeds both cover: the speed of each
    sign change of cot_a - cot_b, and the speed range they share (None if they share none)."""
    common = sorted({p["speed"] for p in a} & {p["speed"] for p in b})
    if not common:
        return {"shared_speeds": None, "crossings": []}
    ca, cb = ({p["speed"]: p["cot"] for p in c} for c in (a, b))
    diff = np.array([ca[s] - cb[s] for s in common])
    found = [float(0.5 * (common[i] + common[i + 1])) for i in range(len(common) - 1)
             if np.sign(diff[i]) != np.sign(diff[i + 1]) and diff[i] != 0]
    return {"shared_speeds": [common[0], common[-1]], "crossings": found}


def composite_speed_by_distance(policy, episodes: int, seed: int) -> list[dict]:
    """The composite `policy`'s median forward speed per DISTANCE_BIN of distance to the goal (upright steps)."""
    from skillswitch.evaluate.multiskill import evaluation_goal_config, goal_batch

    rollout, _ = goal_batch(policy, evaluation_goal_config(policy), episodes, seed)
    upright = ~rollout.fallen
    d, v = rollout.distance[upright], rollout.forward_speed[upright]
    bins = np.floor(d / DISTANCE_BIN).astype(int)
    return [{"distance": float((b + 0.5) * DISTANCE_BIN), "speed": float(np.median(v[bins == b])),
             "steps": int((bins == b).sum())} for b in np.unique(bins) if (bins == b).sum() >= MIN_WINDOWS]


def energetics(policies: str | Path, episodes: int = 10, seed: int = 1_000_000, progress_bar: bool = True
               ) -> tuple[dict, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Every gait's curve, their crossings at the composite's two switches, and the composite's
    speed at its switch distances (if `policies/multiskill` exists); and each gait's windows
    (speeds, costs of transport), for the figure."""
    from tqdm import tqdm

    policies = Path(policies)
    missing = [g for g in GAITS if not (policies / g / "policy.json").is_file()]
    if missing:
        raise SkillswitchError(f"{policies}: no expert for {', '.join(missing)} (expected {policies}/<gait>/policy.json)")
    gaits, raw = {}, {}
    for g in tqdm(GAITS, desc="energetics", unit="gait", disable=not progress_bar):
        speeds, cots = gait_windows(policies, g, episodes, seed)
        raw[g] = (speeds, cots)
        gaits[g] = {"windows": len(speeds), "speed_range": [float(speeds.min()), float(speeds.max())] if len(speeds) else None,
                    "median_speed": float(np.median(speeds)) if len(speeds) else None,
                    "median_cot": float(np.median(cots)) if len(cots) else None, "curve": curve(speeds, cots)}
    out = {"episodes": episodes, "seed": seed, "window_s": 1.0, "gaits": gaits,
           "switches": {f"{a}->{b}": crossings(gaits[a]["curve"], gaits[b]["curve"]) for a, b in SWITCH_PAIRS}}
    composite = policies / "multiskill"
    if (composite / "multiskill.json").is_file():
        from skillswitch.policies.multiskill import load_multiskill

        policy = load_multiskill(composite)
        meta = policy.metadata
        by_distance = composite_speed_by_distance(policy, episodes, seed)
        at = lambda x: min(by_distance, key=lambda p: abs(p["distance"] - x))["speed"] if by_distance else None
        out["composite"] = {"x1": meta["x1"], "x2": meta["x2"], "speed_at_x1": at(meta["x1"]),
                            "speed_at_x2": at(meta["x2"]), "speed_by_distance": by_distance}
    return out, raw


def energetics_figure(result: dict, windows: dict[str, tuple[np.ndarray, np.ndarray]], png: str | Path) -> Path:
    """Left: every window's (speed, CoT) per gait and the binned medians; right: the composite's
    speed against distance to the goal with its switch distances."""
    from skillswitch.evaluate.figures import _pyplot, save_figure
    from skillswitch.evaluate.showcase import EXPERT_COLORS

    plt = _pyplot()
    panels = 2 if "composite" in result else 1
    fig, axes = plt.subplots(1, panels, figsize=(6.0 * panels, 4.4), squeeze=False)
    ax = axes[0][0]
    for g in GAITS:
        speeds, cots = windows[g]
        ax.scatter(speeds, cots, s=4, alpha=0.25, color=EXPERT_COLORS[g])
        c = result["gaits"][g]["curve"]
        ax.plot([p["speed"] for p in c], [p["cot"] for p in c], "-o", ms=3, color=EXPERT_COLORS[g], label=g)
    for name, s in result["switches"].items():
        for x in s["crossings"]:
            ax.axvline(x, color="grey", ls=":", lw=1)
    ax.set_xlabel("speed, m/s (1 s windows)")
    ax.set_ylabel("mechanical cost of transport")
    ax.set_ylim(0, min(8.0, ax.get_ylim()[1]))
    ax.set_title("cost of transport per gait")
    ax.legend(fontsize=8)
    if "composite" in result:
        ax = axes[0][1]
        comp = result["composite"]
        ax.plot([p["distance"] for p in comp["speed_by_distance"]], [p["speed"] for p in comp["speed_by_distance"]],
                "-o", ms=3, color="black")
        for x, label in ((comp["x1"], "x1"), (comp["x2"], "x2")):
            ax.axvline(x, color="tab:red", ls="--", lw=1)
            ax.annotate(label, (x, ax.get_ylim()[1]), ha="left", va="top", color="tab:red")
        ax.set_xlabel("distance to the goal, m")
        ax.set_ylabel("composite forward speed, m/s (median)")
        ax.set_title("where the composite switches")
    return save_figure(fig, png)
