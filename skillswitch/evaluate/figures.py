"""Figures (matplotlib, PNG) and videos (MuJoCo offscreen rendering, MP4 via imageio-ffmpeg)."""
from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.robot.constants import CONTROL_HZ, LEGS


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # headless: files only
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, png: str | os.PathLike) -> Path:
    """Lay out `fig`, write it to `png` (folders created as needed) at the figures' one resolution,
    and close it."""
    png = Path(png)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    _pyplot().close(fig)
    return png


# (metrics.jsonl key, panel title) of each learning-curve panel
SKILL_CURVES = (("episode/return", "episode return"), ("gait/contact_match", "contact match (all four feet)"),
                ("gait/forward_speed", "forward speed, m/s"))


def learning_curve(metrics_jsonl: str | os.PathLike, png: str | os.PathLike, title: str = "",
                   panels: tuple[tuple[str, str], ...] = SKILL_CURVES) -> Path:
    """One panel per (key, title) of `panels` against env steps, from a run's metrics.jsonl
    (default: a single skill's episode return, contact match and forward speed)."""
    plt = _pyplot()
    rows = [json.loads(line) for line in Path(metrics_jsonl).read_text().splitlines() if line.strip()]
    steps = np.array([r["env_steps"] for r in rows])
    fig, axes = plt.subplots(1, len(panels), figsize=(4.3 * len(panels), 3.6), squeeze=False)
    for ax, (key, label) in zip(axes[0], panels):
        values = np.array([r.get(key, np.nan) for r in rows], dtype=float)
        ax.plot(steps, values, color="tab:blue")
        ax.set_xlabel("env steps")
        ax.set_title(label)
        ax.grid(alpha=0.3)
    if rows:
        fig.suptitle(f"{title}  ({rows[-1]['env_steps']:,} steps, {rows[-1].get('wall_s', 0) / 60:.0f} min)")
    return save_figure(fig, png)


def footfall_diagram(contact: np.ndarray, png: str | os.PathLike, title: str = "",
                     desired: np.ndarray | None = None, dt: float = 1.0 / CONTROL_HZ) -> Path:
    """Gait diagram: one row per foot (FR, FL, RR, RL), a bar while the foot is in stance;
    the reference pattern, if given, as a pale band under each row."""
    plt = _pyplot()
    contact = np.asarray(contact, dtype=bool)
    T = len(contact)
    fig, ax = plt.subplots(figsize=(10, 2.4))
    for row, leg in enumerate(LEGS):
        y = len(LEGS) - 1 - row
        for series, color, height in ((desired, "#c9d8f0", 0.8), (contact, "#1f3b73", 0.5)):
            if series is None:
                continue
            on = np.asarray(series, dtype=bool)[:, row]
            edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(int), [0]))))
            ax.broken_barh([(a * dt, (b - a) * dt) for a, b in zip(edges[::2], edges[1::2])],
                           (y - height / 2, height), facecolors=color)
    ax.set_yticks(range(len(LEGS)), list(reversed(LEGS)))
    ax.set_xlim(0, T * dt)
    ax.set_xlabel("time, s")
    ax.set_title(title or "footfalls (dark: stance; pale: reference)")
    return save_figure(fig, png)


def write_video(frames, mp4: str | os.PathLike, fps: int = CONTROL_HZ) -> Path:
    """Encode RGB frames (H, W, 3) uint8 as H.264 MP4."""
    import imageio.v2 as imageio

    with imageio.get_writer(str(mp4), fps=fps, codec="libx264", quality=7, macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(frame)
    return Path(mp4)


def render_qpos(qpos, width: int = 640, height: int = 480, camera: str = "track",
                marker_xyz: np.ndarray | None = None, marker_radius: float = 0.08, draft: bool = False):
    """Yield RGB frames of the A1 posed at each recorded `qpos` (T, nq), seen from `camera`.

    Rendering replays a recorded run instead of rendering inside it, so the run's
    batch and its per-robot models stay free of a renderer, and a run can be
    filmed after the fact.  With `marker_xyz` (T, 3) a red ball marks that point
    (e.g. the goal) in each frame, and a red arrow above the trunk points at it,
    so its direction shows while it is out of the camera's view.  A generator:
    `write_video` encodes frame by frame, so a long run never holds all its
    frames in memory.  Needs an offscreen GL backend (MUJOCO_GL=egl) chosen
    before mujoco is first imported.  `draft`: no multisampling, no floor reflection and a
    1024 px shadow map, about 4x faster frames on a software GL (0.1 against 0.4 s here).
    """
    import mujoco

    from skillswitch.robot.constants import load_model

    red = np.array([0.9, 0.1, 0.1, 0.8], dtype=np.float32)
    model = load_model()
    if draft:
        model.vis.quality.offsamples = 0
        model.vis.quality.shadowsize = 1024
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height, width)
    try:
        for t, q in enumerate(np.asarray(qpos)):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            scene = renderer.scene
            if draft:
                scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            if marker_xyz is not None and scene.ngeom + 2 <= scene.maxgeom:
                target = np.asarray(marker_xyz[t], dtype=float)
                ball, arrow = scene.geoms[scene.ngeom], scene.geoms[scene.ngeom + 1]
                mujoco.mjv_initGeom(ball, int(mujoco.mjtGeom.mjGEOM_SPHERE), np.array([marker_radius, 0.0, 0.0]),
                                    target, np.eye(3).ravel(), red)
                start = np.array([q[0], q[1], q[2] + 0.25])
                step = np.array([target[0] - q[0], target[1] - q[1], 0.0])
                step *= min(1.0, 0.4 / max(np.linalg.norm(step), 1e-9))
                mujoco.mjv_initGeom(arrow, int(mujoco.mjtGeom.mjGEOM_ARROW), np.zeros(3), np.zeros(3), np.eye(3).ravel(), red)
                mujoco.mjv_connector(arrow, int(mujoco.mjtGeom.mjGEOM_ARROW), 0.015, start, start + step)
                scene.ngeom += 2
            yield renderer.render()
    finally:
        renderer.close()


def plot_history(history_json: str | os.PathLike | Mapping[str, Any], png: str | os.PathLike) -> Path:
    """The paper's Fig. 4 from a `cma_history.json` (path or loaded dict): best cost, x1, x2 per generation.

    The cost panel shows the best so far, each generation's own best and, where recorded, its
    mean; each generation's candidates are the grey dots behind the x1 and x2 curves, and the
    search distribution's standard deviation the band around them.
    """
    plt = _pyplot()
    if isinstance(history_json, Mapping):
        data = history_json
    else:
        try:
            data = json.loads(Path(history_json).read_text())
        except (OSError, ValueError) as exc:
            raise SkillswitchError(f"cannot read CMA-ES history {history_json}: {exc}") from None
    rows = data.get("generations", [])
    gen = np.array([r["generation"] for r in rows], dtype=float)

    def column(key):
        return np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    axes[0].plot(gen, column("best_cost"), color="tab:blue", label="best so far")
    axes[0].plot(gen, column("generation_best_cost"), ".", color="tab:blue", alpha=0.4, label="generation best")
    if rows and all("generation_mean_cost" in r for r in rows):
        axes[0].plot(gen, column("generation_mean_cost"), "-", color="tab:gray", lw=1, label="generation mean")
    axes[0].set_title("best cost")
    axes[0].legend(fontsize=8)
    for ax, key, k, color in ((axes[1], "x1", 0, "tab:orange"), (axes[2], "x2", 1, "tab:green")):
        for r in rows:
            ax.plot([r["generation"]] * len(r["candidates"]), [c[k] for c in r["candidates"]], ".",
                    color="0.75", markersize=2, zorder=1)
        ax.plot(gen, column(key), color=color, zorder=2)
        if rows and all("stds" in r for r in rows):
            std = np.array([r["stds"][k] for r in rows], dtype=float)
            ax.fill_between(gen, column(key) - std, column(key) + std, color=color, alpha=0.15, lw=0, zorder=1,
                            label="+- search std")
        ax.set_title(f"{key}, m")
        if len(gen):
            ax.annotate(f"{column(key)[-1]:.2f}", (gen[-1], column(key)[-1]), fontsize=8)
    for ax in axes:
        ax.set_xlabel("generation")
        ax.grid(alpha=0.3)
    return save_figure(fig, png)


def bearing_map(by_bearing: Mapping[str, list[dict]], png: str | os.PathLike) -> Path:
    """One polar heat map per title of `by_bearing` (an evaluation's `by_bearing` cells), side by
    side: the goal's |bearing| off the initial heading round the half disc (ahead up, behind down),
    its distance outwards, each cell coloured by its reach and annotated with it and its episodes
    (grey: no episode)."""
    plt = _pyplot()
    colours = plt.get_cmap("viridis")
    fig = plt.figure(figsize=(3.4 * len(by_bearing) + 0.8, 5.2))
    grid = fig.add_gridspec(1, len(by_bearing) + 1, width_ratios=[1.0] * len(by_bearing) + [0.06])
    for k, (title, cells) in enumerate(by_bearing.items()):
        ax = fig.add_subplot(grid[0, k], projection="polar")
        ax.set_rorigin(-3.0)   # a hole in the middle, so the nearest ring has room for its labels
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
        ax.set_thetamin(0)
        ax.set_thetamax(180)
        for c in cells:
            (b_lo, b_hi), (d_lo, d_hi) = np.deg2rad(c["bearing_deg"]), c["distance_m"]
            reach = c["reach"]
            ax.bar((b_lo + b_hi) / 2, d_hi - d_lo, width=b_hi - b_lo, bottom=d_lo, edgecolor="white",
                   color="0.85" if reach is None else colours(reach))
            label = f"{'-' if reach is None else f'{reach:.2f}'}\nn={c['episodes']}"
            ax.text((b_lo + b_hi) / 2, (d_lo + d_hi) / 2, label, ha="center", va="center", fontsize=7,
                    color="black" if reach is None or reach > 0.5 else "white")
        ax.set_xticks(np.deg2rad([0, 45, 90, 135, 180]))
        ax.set_yticks(sorted({d for c in cells for d in c["distance_m"]}))
        ax.tick_params(labelsize=7)
        ax.set_title(title, pad=18)
    fig.colorbar(plt.cm.ScalarMappable(cmap=colours, norm=plt.Normalize(0, 1)), cax=fig.add_subplot(grid[0, -1]),
                 label="reach (fraction of the cell's episodes)")
    fig.suptitle("goals by |bearing| off the initial heading (deg) and distance (m)", fontsize=10)
    return save_figure(fig, png)


def robustness_figure(result: Mapping[str, Any], png: str | os.PathLike) -> Path:
    """`evaluate.robustness.robustness`'s result as two heat maps, conditions down, policies across: the
    fall rate (recovery: the share that did not get up), and the quality of what did not fall, each
    expert's contact match and the composite's goals-ahead reach; annotated, grey where it does not apply."""
    plt = _pyplot()
    conditions = result["conditions"]
    policies = {**result["experts"], **({"composite": result["composite"]} if result["composite"] else {})}

    def falls(name: str, r: dict):
        return 1.0 - r["recovery_success_rate"] if r.get("recovery_success_rate") is not None else r["fall_rate"]

    def quality(name: str, r: dict):
        return r["goal_reach_rate_front"] if name == "composite" else r.get("contact_match")

    fig, axes = plt.subplots(1, 2, figsize=(2.0 + 1.1 * len(policies) * 2, 1.0 + 0.42 * len(conditions)))
    panels = ((falls, "falls (recovery: did not get up)", "Reds"),
              (quality, "contact match (composite: goals ahead reached)", "Greens"))
    for ax, (value, title, cmap) in zip(axes, panels):
        grid = np.array([[np.nan if (v := value(p, policies[p][c["name"]])) is None else v for p in policies]
                         for c in conditions], dtype=float)
        ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=0.0, vmax=1.0, aspect="auto")
        for (row, col), v in np.ndenumerate(grid):
            ax.text(col, row, "-" if np.isnan(v) else f"{v:.2f}", ha="center", va="center", fontsize=7,
                    color="white" if v > 0.6 else "black")
        ax.set_xticks(range(len(policies)), list(policies), fontsize=8, rotation=30)
        ax.set_yticks(range(len(conditions)), [c["label"] for c in conditions] if ax is axes[0] else [], fontsize=7)
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"deployment conditions: {result['episodes']} episodes per cell, seed {result['seed']}", fontsize=10)
    return save_figure(fig, png)
