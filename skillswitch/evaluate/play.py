"""`skillswitch play`: steer the composite by moving its goal with the keyboard.

The goal is a carrot held `distance` m from the robot in a compass `direction`
(world frame, so a press turns the robot once instead of forever).  Up / Down
move it 1 m further / nearer (0 to the goal task's farthest goal, 15 m), so
the distance band, and with it the gait, follows; Left / Right turn it 30 deg.
At 0 m the robot stands on its goal.

In the MuJoCo viewer the keys act live (the goal is a red ball, and the speed,
the distance band and the experts' weights are shown in the corner), and so
does a gamepad where Linux has one (`/dev/input/js*`: the left stick or the
d-pad pushed past half way is one press of that arrow); headless,
`--script FILE` presses them at given times and `--record FILE.mp4` films the
run.  A script is one press a line, `TIME_S KEY` (KEY: up, down, left, right),
`#` starting a comment: the same keys as the viewer, so a script replays a
session.
"""
from __future__ import annotations

import glob
import math
import queue
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.rollout import DT
from skillswitch.sim.viewer import PassiveViewer
from skillswitch.tasks.goal import BANDS, EXPERTS, band_index

DISTANCE_STEP_M = 1.0
DIRECTION_STEP_DEG = 30.0
START_DISTANCE_M = 1.0
KEYS = ("up", "down", "left", "right")
GLFW_KEYS = {265: "up", 264: "down", 263: "left", 262: "right"}   # the viewer's key codes for the arrows
AFTER_SCRIPT_S = 3.0   # headless runs go on this long after the last scripted press

# Linux's joystick API (linux/joystick.h): 8-byte events u32 time, s16 value, u8 type, u8 number.
JS_EVENT = struct.Struct("<IhBB")
JS_AXIS, JS_INIT = 0x02, 0x80
# axis number -> (key below -half, key above +half): left stick x, y and the d-pad's hat axes
GAMEPAD_AXES = {0: ("left", "right"), 1: ("up", "down"), 6: ("left", "right"), 7: ("up", "down")}
GAMEPAD_HALF = 16384


@dataclass
class Carrot:
    """A goal held `distance` m from the robot in compass `direction` (rad, world frame)."""

    direction: float
    distance: float = START_DISTANCE_M
    distance_max: float = 15.0

    def press(self, key: str) -> None:
        if key == "up" or key == "down":
            step = DISTANCE_STEP_M if key == "up" else -DISTANCE_STEP_M
            self.distance = float(np.clip(self.distance + step, 0.0, self.distance_max))
        elif key == "left" or key == "right":
            self.direction += math.radians(DIRECTION_STEP_DEG if key == "left" else -DIRECTION_STEP_DEG)
        else:
            raise SkillswitchError(f"unknown key {key!r}; valid: {', '.join(KEYS)}")

    def goal(self, robot_xy: np.ndarray) -> np.ndarray:
        return robot_xy + self.distance * np.array([math.cos(self.direction), math.sin(self.direction)])


def read_script(path: str | Path) -> list[tuple[float, str]]:
    """(time_s, key) presses of a script file, in time order; a bad line is an error naming it."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as err:
        raise SkillswitchError(f"cannot read script {path}: {err.strerror}") from None
    presses = []
    for number, line in enumerate(lines, 1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        try:
            at = float(words[0]) if len(words) == 2 else math.nan
        except ValueError:
            at = math.nan
        if not (math.isfinite(at) and at >= 0 and words[1] in KEYS):
            raise SkillswitchError(f"{path}:{number}: expected 'TIME_S KEY' with TIME_S >= 0 and KEY one of "
                                   f"{', '.join(KEYS)}, got {line.strip()!r}")
        presses.append((at, words[1]))
    return sorted(presses, key=lambda p: p[0])


class GamepadKeys:
    """Arrow presses from joystick events: an axis pushed past half way presses its arrow once,
    and presses again only after it came back inside half way."""

    def __init__(self):
        self.side: dict[int, int] = {}   # axis -> -1, 0 or +1: where it was last

    def keys(self, event_type: int, number: int, value: int) -> list[str]:
        if not event_type & JS_AXIS or number not in GAMEPAD_AXES:
            return []
        side = -1 if value < -GAMEPAD_HALF else (1 if value > GAMEPAD_HALF else 0)
        before, self.side[number] = self.side.get(number, 0), side
        if event_type & JS_INIT or side == 0 or side == before:   # the pad's initial state is no press
            return []
        return [GAMEPAD_AXES[number][0 if side < 0 else 1]]


def read_gamepad(stream, put) -> None:
    """Call `put(key)` for each arrow press in a joystick event stream, until it ends."""
    keys = GamepadKeys()
    while len(chunk := stream.read(JS_EVENT.size)) == JS_EVENT.size:
        _, value, event_type, number = JS_EVENT.unpack(chunk)
        for key in keys.keys(event_type, number, value):
            put(key)


def start_gamepad(put) -> str | None:
    """Read the first Linux joystick device, if any, on a daemon thread; its path or None."""
    for path in sorted(glob.glob("/dev/input/js*")):
        try:
            stream = open(path, "rb", buffering=0)
        except OSError:
            continue
        threading.Thread(target=read_gamepad, args=(stream, put), daemon=True, name="gamepad").start()
        return path
    return None


def status_text(speed: float, distance: float, band: str, weights: np.ndarray) -> tuple[str, str]:
    """The viewer's corner text: labels and values, one per line."""
    labels = ["speed", "goal", *EXPERTS]
    values = [f"{speed:.2f} m/s", f"{distance:.0f} m, {band}", *(f"{w:.2f}" for w in weights)]
    return "\n".join(labels), "\n".join(values)


@dataclass
class PlayLog:
    """Per-step records of a play session (after each step)."""

    goal_xy: list = field(default_factory=list)
    base_xy: list = field(default_factory=list)
    distance: list = field(default_factory=list)   # the carrot's, as commanded
    leader: list = field(default_factory=list)     # the leading expert's name
    forward_speed: list = field(default_factory=list)
    qpos: list = field(default_factory=list)


def play(policy, script: list[tuple[float, str]] = (), seconds: float | None = None, record: str | Path | None = None,
         size: tuple[int, int] = (640, 480), viewer: bool = False, progress_bar: bool = True, seed: int = 0) -> PlayLog:
    """Run `policy` (a composite) on one robot whose goal is a `Carrot`, pressing `script`'s keys
    at their times; with `viewer`, in the MuJoCo viewer (arrow keys live, real time, until it
    closes or `seconds` pass); with `record`, write the run as an MP4.  Headless runs last
    `seconds`, by default until AFTER_SCRIPT_S after the last press."""
    from tqdm import tqdm

    from skillswitch.evaluate.multiskill import evaluation_goal_config
    from skillswitch.tasks.goal import GoalTask
    from skillswitch.tasks.runner import run

    if seconds is None and not viewer:
        seconds = (script[-1][0] if script else 0.0) + AFTER_SCRIPT_S
    config = evaluation_goal_config(policy)
    task = GoalTask(config, num=1, seed=seed)
    task.reset()
    heading = task.sim.state.base_rot[0, :2, 0]
    carrot = Carrot(math.atan2(heading[1], heading[0]), distance_max=config.goal_distance_max)
    due = list(script)
    pressed: queue.SimpleQueue[str] = queue.SimpleQueue()   # the viewer's keys, from its thread
    log = PlayLog()
    handle = None
    if viewer:
        def on_key(code: int) -> None:
            if code in GLFW_KEYS:
                pressed.put(GLFW_KEYS[code])

        handle = PassiveViewer(task.sim.models[0], task.sim.datas[0], key_callback=on_key)
        start_gamepad(pressed.put)
    weights_now = np.zeros(len(EXPERTS))
    steps = int(round(seconds / DT)) if seconds is not None else None
    bar = tqdm(total=steps, unit="step", disable=not progress_bar or viewer, dynamic_ncols=True, desc="play")

    def steer(task, t: int) -> None:
        while due and due[0][0] <= t * DT + 1e-9:
            carrot.press(due.pop(0)[1])
        while not pressed.empty():
            carrot.press(pressed.get())
        task.set_goal(0, carrot.goal(task.sim.state.base_pos[0, :2]))

    def act(obs: np.ndarray, t: int) -> np.ndarray:
        mean, _, weights = policy.gaussian(obs)
        weights_now[:] = weights[0]
        log.leader.append(EXPERTS[int(weights[0].argmax())])
        return np.tanh(mean)

    def keep(step) -> None:
        s = step.state
        log.goal_xy.append(task.goal_xy[0].copy())
        log.base_xy.append(s.base_pos[0, :2].copy())
        log.distance.append(carrot.distance)
        log.forward_speed.append(float(s.lin_vel_heading[0, 0]))
        if record is not None:
            log.qpos.append(task.sim.datas[0].qpos.copy())
        bar.update()
        if handle is not None:
            band = BANDS[int(band_index(np.asarray(carrot.distance), task.x1, task.x2))]
            with handle.lock():   # the viewer's thread reads its scene
                _show_goal(handle, task.goal_xy[0])
            handle.set_text(*status_text(log.forward_speed[-1], carrot.distance, band, weights_now))   # locks itself
            handle.sync()
            time.sleep(max(0.0, started + (step.t + 1) * DT - time.monotonic()))   # real time

    started = time.monotonic()
    try:
        t = 0
        while (steps is None or t < steps) and (handle is None or handle.is_running()):
            chunk = 1 if handle is not None else steps   # the viewer: one step at a time, until it closes
            run(task, act, chunk, on_step=keep, before_step=lambda task, k: steer(task, t + k))
            t += chunk
    finally:
        bar.close()
        if handle is not None:
            handle.close()
    if record is not None:
        _record(log, record, size, progress_bar)
    return log


def _show_goal(handle, goal_xy: np.ndarray, radius: float = 0.08) -> None:
    """The goal as a red ball in the viewer's own scene."""
    import mujoco

    scene = handle.user_scn
    scene.ngeom = 0
    mujoco.mjv_initGeom(scene.geoms[0], int(mujoco.mjtGeom.mjGEOM_SPHERE), np.array([radius, 0.0, 0.0]),
                        np.array([goal_xy[0], goal_xy[1], radius]), np.eye(3).ravel(),
                        np.array([0.9, 0.1, 0.1, 0.8], dtype=np.float32))
    scene.ngeom = 1


def _record(log: PlayLog, mp4: str | Path, size: tuple[int, int], progress_bar: bool) -> None:
    from tqdm import tqdm

    from skillswitch.evaluate.figures import render_qpos, write_video

    radius = 0.08
    goal = np.concatenate((np.array(log.goal_xy), np.full((len(log.goal_xy), 1), radius)), axis=1)
    frames = render_qpos(np.array(log.qpos), *size, marker_xyz=goal, marker_radius=radius, draft=True)
    write_video(tqdm(frames, total=len(log.qpos), unit="frame", desc="video", disable=not progress_bar,
                     dynamic_ncols=True), mp4)
