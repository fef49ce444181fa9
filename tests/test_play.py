"""`skillswitch play`: the carrot goal, script files, a scripted headless session and its MP4."""
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from skillswitch.cli import main
from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.play import JS_EVENT, Carrot, play, read_gamepad, read_script, status_text
from skillswitch.policies.multiskill import load_multiskill

SHIPPED = Path(__file__).resolve().parents[1] / "policies"


def test_the_keys_move_the_carrot_further_nearer_and_round():
    carrot = Carrot(direction=0.0, distance=1.0, distance_max=3.0)
    for key in ("up", "up", "up", "left", "left", "left"):
        carrot.press(key)
    assert carrot.distance == 3.0   # held at the farthest goal
    np.testing.assert_allclose(carrot.goal(np.array([1.0, 1.0])), [1.0, 4.0], atol=1e-9)   # 90 deg left of +x
    for key in ("down",) * 5 + ("right",):
        carrot.press(key)
    assert carrot.distance == 0.0 and carrot.direction == pytest.approx(math.radians(60))
    with pytest.raises(SkillswitchError, match="unknown key 'jump'"):
        carrot.press("jump")


def test_a_script_is_timed_presses_and_a_bad_line_names_its_place(tmp_path):
    script = tmp_path / "keys.txt"
    script.write_text("# warm up\n1.5 left\n\n0.5 up   # faster\n")
    assert read_script(script) == [(0.5, "up"), (1.5, "left")]
    script.write_text("0.5 up\nsoon left\n")
    with pytest.raises(SkillswitchError, match=r"keys.txt:2: expected 'TIME_S KEY'"):
        read_script(script)
    script.write_text("-1 up\n")
    with pytest.raises(SkillswitchError, match=r"keys.txt:1:"):
        read_script(script)
    with pytest.raises(SkillswitchError, match="cannot read script"):
        read_script(tmp_path / "missing.txt")


def test_the_shipped_script_puts_goals_beside_and_behind_and_ends_standing():
    presses = read_script(Path(__file__).resolve().parents[1] / "docs" / "play_script.txt")
    carrot = Carrot(direction=0.0)
    directions = []
    for _, key in presses:
        carrot.press(key)
        directions.append(math.degrees(carrot.direction))
    assert carrot.distance == 0.0
    assert max(directions) - min(directions) >= 180.0 - 1e-9   # a goal opposite an earlier one


def test_a_scripted_session_steers_the_goal_as_pressed():
    policy = load_multiskill(SHIPPED / "multiskill")
    log = play(policy, [(0.2, "up"), (0.4, "up"), (0.6, "left")], seconds=1.0, progress_bar=False)
    assert len(log.leader) == 25 and set(log.leader) <= {"recovery", "trot", "pace", "bound", "gallop"}
    assert log.distance[0] == 1.0 and log.distance[5] == 2.0 and log.distance[-1] == 3.0
    offset = np.array(log.goal_xy) - np.array(log.base_xy)
    # the goal is set before each step, so after the step it is the robot's move away from the carrot
    assert np.linalg.norm(offset[-1]) == pytest.approx(3.0, abs=0.2)
    turned = math.atan2(offset[-1, 1], offset[-1, 0]) - math.atan2(offset[10, 1], offset[10, 0])
    assert turned == pytest.approx(math.radians(30), abs=0.1)


def test_play_records_headless_and_refuses_what_it_cannot_do(tmp_path, monkeypatch, capsys):
    script = tmp_path / "keys.txt"
    script.write_text("0.2 up\n")
    video = tmp_path / "play.mp4"
    done = subprocess.run([sys.executable, "-m", "skillswitch.cli", "play", "--policy", str(SHIPPED / "multiskill"),
                           "--script", str(script), "--record", str(video), "--seconds", "0.6", "--size", "96x64",
                           "--quiet"], capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"},
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert video.stat().st_size > 0 and json.loads(done.stdout)["seconds"] == pytest.approx(0.6)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["play", "--policy", str(SHIPPED / "multiskill")]) == 2
    assert "needs a display" in capsys.readouterr().err
    assert main(["play", "--policy", str(SHIPPED / "multiskill"), "--record", str(video)]) == 2
    assert "--record needs --script" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="needs Xvfb (make test installs Debian's xvfb)")
def test_play_opens_the_viewer_where_a_display_exists(tmp_path):
    display = f":{os.getpid() % 500 + 600}"
    server = subprocess.Popen(["Xvfb", display, "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    script = tmp_path / "keys.txt"
    script.write_text("0.2 left\n")
    try:
        # the viewer's GLFW, not the EGL this process's mujoco chose (and told PyOpenGL of)
        environment = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
        environment["DISPLAY"] = display
        for _ in range(20):   # Xvfb takes a moment to accept clients
            out = subprocess.run([sys.executable, "-m", "skillswitch.cli", "play", "--policy",
                                  str(SHIPPED / "multiskill"), "--script", str(script), "--seconds", "0.4"],
                                 env=environment, capture_output=True, text=True, timeout=120)
            if out.returncode == 0:
                break
            time.sleep(0.5)
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout.splitlines()[-1])["seconds"] == pytest.approx(0.4)
    finally:
        server.terminate()
        server.wait()


def test_a_gamepad_stick_or_d_pad_past_half_way_presses_its_arrow_once_per_push():
    import io

    axis, button, init = 0x02, 0x01, 0x80
    events = [(0, 32767, axis | init, 1), (0, 0, axis, 1),   # the pad's initial state is no press
              (1, 20000, axis, 0), (2, 30000, axis, 0),   # right, held: one press
              (3, 0, axis, 0), (4, 20000, axis, 0),       # back and again: a second
              (5, -32767, axis, 1), (6, -1000, axis, 1),  # stick up
              (7, 32767, axis, 7), (8, 0, axis, 7),       # d-pad down
              (9, 1, button, 0), (10, -32767, axis, 3)]   # a button and an unmapped axis: nothing
    stream = io.BytesIO(b"".join(JS_EVENT.pack(*e) for e in events) + b"\x00\x01")   # a torn last event
    pressed = []
    read_gamepad(stream, pressed.append)
    assert pressed == ["right", "right", "up", "down"]
    labels, values = status_text(1.234, 6.0, "mid", np.array([0.0, 0.1, 0.0, 0.8, 0.1]))
    assert labels.splitlines() == ["speed", "goal", "recovery", "trot", "pace", "bound", "gallop"]
    assert values.splitlines()[:2] == ["1.23 m/s", "6 m, mid"] and values.splitlines()[5] == "0.80"

