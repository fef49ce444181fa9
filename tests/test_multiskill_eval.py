"""Multi-skill evaluation: goal reaching, falls, per-band expert weights, showcase, CLI and report."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import write_random_experts

from skillswitch.cli import main
from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.multiskill import (BANDS, BEARING_EDGES_DEG, CONTEXTS, DISTANCE_EDGES_M, evaluate_multiskill,
                                             evaluation_goal_config, robot_falls)
from skillswitch.evaluate.showcase import showcase_run
from skillswitch.evaluate.rollout import DT
from skillswitch.policies.composite import gating_inputs
from skillswitch.policies.multiskill import load_multiskill, save_multiskill, switching_policy
from skillswitch.policies.saved import load_policy
from skillswitch.tasks.goal import EXPERTS, GOAL_OBS, GOAL_REACHED_M, GoalConfig, GoalTask, band_index

EVAL_KEYS = {"episodes", "seed", "push_n", "goal_reach_rate", "goal_reach_rate_front", "mean_time_to_goal_s",
             "fall_rate", "recovered_falls", "x1", "x2", "bands", "by_bearing", "objectives"}


def save_experts(root, scale=0.3, seed=0):
    """Five experts with the metadata their single-skill tasks write (scale 0: every action 0, the robot stands)."""
    write_random_experts(root, seed=seed, scale=scale)
    return {name: load_policy(root / name) for name in EXPERTS}


def gating_weights(rng, bias_to=None, hidden=16, inputs=len(gating_inputs())):
    g = {"w0": rng.normal(0, 0.3, (inputs, hidden)), "b0": np.zeros(hidden),
         "w1": rng.normal(0, 0.3, (hidden, hidden)), "b1": np.zeros(hidden),
         "w2": rng.normal(0, 0.3, (hidden, len(EXPERTS))), "b2": np.zeros(len(EXPERTS))}
    if bias_to is not None:
        g["b2"][EXPERTS.index(bias_to)] = 30.0
    return {k: v.astype(np.float32) for k, v in g.items()}


# goals within 6 m and switches at 2 / 4 m, so a few episodes cover every band
METADATA = {"weighting": "product", "x1": 2.0, "x2": 4.0, "goal_config": {"goal_distance_max": 6.0}}


@pytest.fixture(scope="module")
def policies_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("policies")
    experts = save_experts(root)
    save_multiskill(root / "multiskill", gating_weights(np.random.default_rng(1)), experts, METADATA)
    return root


def test_x1_x2_move_the_switches_of_a_gating_that_observes_them(policies_dir, tmp_path, capsys):
    experts = {name: load_policy(policies_dir / name) for name in EXPERTS}
    told = {**METADATA, "goal_config": {**METADATA["goal_config"], "observe_thresholds": True}}
    g = gating_weights(np.random.default_rng(1), inputs=len(gating_inputs()) + 2)
    g["w0"][-2:] *= 50.0   # weights that hang on the thresholds
    save_multiskill(policies_dir / "told", g, experts, told)
    policy = load_multiskill(policies_dir / "told")
    assert policy.observes_thresholds and len(policy.gating_input) == len(gating_inputs()) + 2
    own = evaluate_multiskill(policy, episodes=3, episode_steps=20)
    moved = evaluate_multiskill(policy, episodes=3, episode_steps=20, thresholds=(0.5, 1.0))
    assert (own["x1"], own["x2"], moved["x1"], moved["x2"]) == (2.0, 4.0, 0.5, 1.0)
    obs = np.zeros((2, policy.gating_input[-1] + 1), np.float32)
    obs[:, -2:] = [[2.0, 4.0], [0.5, 1.0]]
    obs[:, -2:] /= 6.0
    weights = policy.gaussian(obs)[2]
    assert np.abs(weights[0] - weights[1]).max() > 0.1   # the gating network reads the thresholds
    assert main(["eval", "multiskill", "--policy", str(policies_dir / "multiskill"), "--x1", "1"]) == 2
    assert "does not observe the switch distances" in capsys.readouterr().err


def test_falls_last_until_upright_and_recovery_needs_a_hold_within_three_seconds():
    T = 250
    tilt, height = np.full(T, 5.0), np.full(T, 0.25)
    tilt[20:40] = 90.0                 # down 0.8 s, then upright: recovered
    tilt[100:104] = 90.0               # down again, briefly upright (4 steps), down, up at 200: too late
    tilt[108:200] = 90.0
    tilt[240:] = 90.0                  # falls 0.4 s before the end: cannot tell
    falls = robot_falls(tilt > 60, tilt, height)
    assert [(f.onset, f.upright_step, f.recovered) for f in falls] == [(20, 40, True), (100, 200, False), (240, None, None)]
    assert robot_falls(np.zeros(T, bool), tilt, height) == []


def test_a_robot_that_gets_up_and_bounds_on_has_recovered():
    """A bounding trunk (pitching 20 deg, 0.20 m high) is back on its feet, though it would
    fail single-skill recovery's standing test; one still tilted 40 deg is not."""
    T = 200
    tilt, height = np.full(T, 20.0), np.full(T, 0.20)
    tilt[50:80] = 90.0
    assert [(f.onset, f.upright_step, f.recovered) for f in robot_falls(tilt > 60, tilt, height)] == [(50, 80, True)]
    tilt[80:] = 40.0
    assert [(f.onset, f.upright_step, f.recovered) for f in robot_falls(tilt > 60, tilt, height)] == [(50, None, False)]


def test_a_pushed_random_composite_falls_in_every_episode_and_never_gets_up(policies_dir):
    """Random experts fall within a second or so; a random recovery expert does not get up again."""
    policy = load_multiskill(policies_dir / "multiskill")
    result = evaluate_multiskill(policy, episodes=4, seed=3, push=30.0, episode_steps=100)
    assert EVAL_KEYS <= set(result)
    assert (result["x1"], result["x2"]) == (2.0, 4.0)
    from skillswitch.tasks.objectives import OBJECTIVES

    objectives = result["objectives"]
    assert set(objectives) == set(OBJECTIVES) and objectives["energy"] > 0 and objectives["r_g_raw"] > objectives["r_g"]
    assert objectives["fall_cost"] * 4 == pytest.approx(result["falls"])   # per-episode mean of the same falls
    # measured: 4 falls, none recovered, no goal reached
    assert result["fall_rate"] == 1.0 and result["falls"] >= 4 and result["recovered_falls"] == 0.0
    assert (result["goal_reach_rate"], result["goal_reach_rate_front"], result["mean_time_to_goal_s"]) == (0.0, 0.0, None)
    assert set(result["bands"]) == set(BANDS)
    # a robot that is down is in no band: of the 400 steps, only those before the falls (measured 46)
    assert 0 < sum(b["steps"] for b in result["bands"].values()) < 4 * 25
    for band in result["bands"].values():
        if band["steps"]:
            assert sum(band["dominant_fraction"].values()) == pytest.approx(1.0)
            assert sum(band["mean_weights"].values()) == pytest.approx(1.0, abs=1e-5)
            assert set(band["dominant_fraction"]) == set(EXPERTS)
        else:
            assert (band["dominant_fraction"], band["mean_weights"], band["gait"]) == (None, None, "none")
    json.dumps(result)  # what --json prints


def test_a_standing_composite_spends_every_step_in_the_band_of_its_goals_distance(tmp_path):
    """The robot stands (every action 0), so each episode's steps all lie at its goal's starting distance:
    at the goal (reached at the first step), or in the band of x1 = 2, x2 = 4 m that distance falls in."""
    experts = save_experts(tmp_path, scale=0.0)
    save_multiskill(tmp_path / "multiskill", gating_weights(np.random.default_rng(1)), experts, METADATA)
    policy = load_multiskill(tmp_path / "multiskill")
    episodes, steps, seed = 6, 100, 2
    result = evaluate_multiskill(policy, episodes=episodes, seed=seed, episode_steps=steps)
    task = GoalTask(evaluation_goal_config(policy, episode_steps=steps), num=episodes, seed=seed)
    task.reset()
    start = np.linalg.norm(task.goal_xy - task.sim.state.base_pos[:, :2], axis=1)   # seed 2: 4.13 3.33 0.25 1.78 5.56 4.71 m
    at_goal = start < GOAL_REACHED_M
    band = band_index(start, 2.0, 4.0)
    assert at_goal.sum() == 1 and set(band[~at_goal]) == {0, 1, 2}
    assert {name: result["bands"][name]["steps"] for name in BANDS} == {
        name: steps * int((band[~at_goal] == k).sum()) for k, name in enumerate(BANDS)}
    assert result["goal_reach_rate"] == at_goal.mean() and result["mean_time_to_goal_s"] == pytest.approx(DT)
    assert (result["fall_rate"], result["falls"], result["recovered_falls"]) == (0.0, 0, None)


def test_evaluations_draw_the_tasks_own_goals_whatever_training_oversampled(tmp_path):
    from skillswitch.policies.multiskill import trained_goal_config

    experts = save_experts(tmp_path, scale=0.0)
    oversampled = {**METADATA, "goal_config": {**METADATA["goal_config"], "near_goal_fraction": 0.5,
                                               "near_goal_distance_m": 1.0}}
    save_multiskill(tmp_path / "multiskill", gating_weights(np.random.default_rng(1)), experts, oversampled)
    policy = load_multiskill(tmp_path / "multiskill")
    assert trained_goal_config(policy).near_goal_fraction == 0.5
    config = evaluation_goal_config(policy)
    assert config.near_goal_fraction == 0.0 and config.fallen_start_prob == 0.0
    task = GoalTask(config, num=200, seed=3)
    task.reset()
    assert (task.drawn_goal_distance > 1.0).mean() > 0.75   # U(0, 6): 5/6 beyond 1 m


def test_by_bearing_puts_each_goal_in_its_cell_with_its_own_reach(tmp_path):
    """A standing robot reaches exactly the goals drawn within 0.5 m (seed 17: three, all at 45-90 deg), so
    each cell's episodes and reach follow from the goals the task drew, counted here cell by cell."""
    experts = save_experts(tmp_path, scale=0.0)
    save_multiskill(tmp_path / "multiskill", gating_weights(np.random.default_rng(1)), experts,
                    {"weighting": "product", "x1": 2.0, "x2": 5.0})   # goals over the whole 15 m
    policy = load_multiskill(tmp_path / "multiskill")
    episodes, steps, seed = 36, 3, 17
    result = evaluate_multiskill(policy, episodes=episodes, seed=seed, episode_steps=steps)
    task = GoalTask(evaluation_goal_config(policy, episode_steps=steps), num=episodes, seed=seed)
    task.reset()
    offset = task.goal_xy - task.sim.state.base_pos[:, :2]
    distance, bearing = task.drawn_goal_distance, task.drawn_goal_bearing_deg
    np.testing.assert_allclose(distance, np.linalg.norm(offset, axis=1))
    np.testing.assert_allclose(bearing, np.rad2deg(np.arctan2(offset[:, 1], offset[:, 0])))
    assert (bearing < 0).any() and (bearing > 0).any()
    reached = distance < GOAL_REACHED_M
    assert reached.sum() == 3
    cells = result["by_bearing"]
    assert len(cells) == 12 and sum(c["episodes"] for c in cells) == episodes
    for c in cells:
        (b_lo, b_hi), (d_lo, d_hi) = c["bearing_deg"], c["distance_m"]
        assert (b_lo, b_hi) in zip(BEARING_EDGES_DEG, BEARING_EDGES_DEG[1:])
        assert (d_lo, d_hi) in zip(DISTANCE_EDGES_M, DISTANCE_EDGES_M[1:])
        inside = [n for n in range(episodes) if b_lo <= abs(bearing[n]) < b_hi and d_lo <= distance[n] < d_hi]
        assert c["episodes"] == len(inside) > 0, c
        assert c["reach"] == pytest.approx(np.mean(reached[inside])), c
        assert c["mean_time_s"] == (pytest.approx(DT) if reached[inside].any() else None), c
        assert c["falls"] == 0.0
    near_side = next(c for c in cells if c["bearing_deg"] == [45.0, 90.0] and c["distance_m"] == [0.0, 5.0])
    assert near_side["reach"] == pytest.approx(3 / near_side["episodes"]) and near_side["reach"] < 1.0


@pytest.mark.parametrize("favourite", ["gallop", "recovery"])
def test_a_gating_network_biased_to_one_expert_makes_it_dominate_every_band(tmp_path, favourite):
    experts = save_experts(tmp_path, scale=0.0)  # the robot stands still: every goal stays in its band
    save_multiskill(tmp_path / "multiskill", gating_weights(np.random.default_rng(2), bias_to=favourite), experts, METADATA)
    result = evaluate_multiskill(load_multiskill(tmp_path / "multiskill"), episodes=6, seed=5, episode_steps=20)
    assert result["fall_rate"] == 0.0 and result["goal_reach_rate"] < 1.0
    for name, band in result["bands"].items():
        assert band["steps"] > 0, name
        assert band["dominant_fraction"][favourite] == 1.0, name
        assert band["mean_weights"][favourite] > 0.99, name


def test_a_changed_expert_is_an_error_naming_it(tmp_path, capsys):
    experts = save_experts(tmp_path)
    save_multiskill(tmp_path / "multiskill", gating_weights(np.random.default_rng(0)), experts, METADATA)
    write_random_experts(tmp_path / "retrained", seed=9)  # another bound, written over the composed one
    (tmp_path / "retrained" / "bound" / "policy.npz").replace(tmp_path / "bound" / "policy.npz")
    with pytest.raises(SkillswitchError, match="expert 'bound'"):
        load_multiskill(tmp_path / "multiskill")
    assert main(["eval", "multiskill", "--policy", str(tmp_path / "multiskill")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("skillswitch: error: expert 'bound'") and "\n" not in err


def test_eval_multiskill_cli_prints_json_and_a_table(policies_dir, capsys):
    assert main(["eval", "multiskill", "--policy", str(policies_dir / "multiskill"), "--episodes", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert EVAL_KEYS <= set(result) and result["episodes"] == 2 and result["episode_s"] == 10.0
    assert main(["eval", "multiskill", "--policy", str(policies_dir / "multiskill"), "--episodes", "2", "--json",
                 "--episode-s", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["episode_s"] == 2.0


def test_switching_baseline_acts_with_the_bands_expert_or_recovery_when_tilted(policies_dir):
    policy = switching_policy(policies_dir, ("pace", "bound", "gallop"), x1=2.0, x2=5.0)
    task = GoalTask(GoalConfig(), num=4, seed=0)
    obs = task.reset()
    obs[:, GOAL_OBS] = np.array([[1.0, 0.0], [0.0, 3.0], [-9.0, 0.0], [1.0, 1.0]]) / 15.0
    obs[:, 0:3] = [0.0, 0.0, -1.0]   # upright (some goal episodes start fallen)
    obs[3, 0:3] = [0.0, -1.0, 0.0]   # lying on its side: gravity along the base y axis
    mean, log_std, weights = policy.gaussian(obs)
    chosen = ["pace", "bound", "gallop", "recovery"]
    assert weights.argmax(axis=1).tolist() == [EXPERTS.index(n) for n in chosen] and (weights.sum(axis=1) == 1).all()
    inputs = {"recovery": list(range(21))}
    for n, name in enumerate(chosen):
        k = EXPERTS.index(name)
        expert = policy.experts[name]
        columns = inputs.get(name) or list(range(21)) + [GOAL_OBS.stop + 2 * (k - 1), GOAL_OBS.stop + 2 * k - 1]
        own_mean, own_log_std = expert.gaussian(obs[n:n + 1, columns])
        np.testing.assert_allclose(mean[n], own_mean[0], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(log_std[n], own_log_std[0], rtol=1e-5, atol=1e-6)


def test_eval_switching_cli_scores_the_baseline_and_rejects_bad_bands(policies_dir, capsys):
    assert main(["eval", "switching", "--policy", str(policies_dir), "--bands", "trot,trot,gallop",
                 "--episodes", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert EVAL_KEYS <= set(result) and result["band_experts"] == {"near": "trot", "mid": "trot", "far": "gallop"}
    assert result["bands"]["near"]["steps"] == 0 or result["bands"]["near"]["dominant_fraction"]["trot"] == 1.0
    assert main(["eval", "switching", "--policy", str(policies_dir), "--bands", "trot,walk,gallop"]) == 2
    assert "bands must name three experts" in capsys.readouterr().err


def test_showcase_moves_the_goal_away_and_knocks_the_robot_over(tmp_path):
    experts = save_experts(tmp_path, scale=0.0)
    save_multiskill(tmp_path / "multiskill", gating_weights(np.random.default_rng(0)), experts, METADATA)
    run = showcase_run(load_multiskill(tmp_path / "multiskill"), seconds=4.0, goals_ahead_m=(1.0, 3.0, 5.0, 1.0))
    steps = int(round(4.0 / DT))
    assert run["weights"].shape == (steps, 5) and run["foot_contact"].shape == (steps, 4)
    assert run["qpos"].shape[0] == steps and len(run["time"]) == steps
    # the standing robot sees each goal at its distance: the run passes through every band
    for k, ahead in enumerate((1.0, 3.0, 5.0)):
        assert run["distance"][k * 25] == pytest.approx(ahead, abs=0.1)
    assert set(run["context"]) <= set(CONTEXTS) and set(BANDS) <= set(run["context"][:75])
    assert run["fallen"][50:].any() and "down" in set(run["context"][50:])


def test_report_multiskill_ships_a_folder(policies_dir, tmp_path):
    run = tmp_path / "run"
    save_multiskill(run, load_multiskill(policies_dir / "multiskill").gating,
                    {n: load_policy(policies_dir / n) for n in EXPERTS}, METADATA)
    (run / "config.yaml").write_text("train:\n  seed: 0\n")
    (run / "metrics.jsonl").write_text("".join(json.dumps({"env_steps": 1000 * i, "episode/return": float(i), "wall_s": 60 * i})
                                               + "\n" for i in range(1, 4)))
    candidates = [[1.5, 4.5, -1.0], [2.5, 5.5, -2.0]]
    (run / "cma_history.json").write_text(json.dumps({"generations": [
        {"generation": g, "x1": 2.0, "x2": 5.0, "best_cost": -2.0, "generation_best_cost": -2.0, "candidates": candidates}
        for g in (1, 2)]}))
    out = policies_dir / "shipped"
    code = ("import sys; from skillswitch.ship import ship_policy; ship_policy('multiskill', sys.argv[1], sys.argv[2], "
            "episodes=1, showcase_s=1.0, video_size=(160, 120), episode_steps=20)")
    done = subprocess.run([sys.executable, "-c", code, str(run), str(out)], capture_output=True, text=True,
                          env={**os.environ, "MUJOCO_GL": "egl"}, timeout=300)
    assert done.returncode == 0, done.stderr
    for name in ("gating.npz", "multiskill.json", "config.yaml", "cma_history.json", "eval.json", "cma_es.png",
                 "learning_curve.png", "showcase.png", "weight_bars.png", "footfalls.png", "video.mp4"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    refs = json.loads((out / "multiskill.json").read_text())["experts"]
    assert refs["trot"]["path"] == os.path.join("..", "trot")
    assert load_multiskill(out).metadata["x1"] == 2.0
    assert EVAL_KEYS <= set(json.loads((out / "eval.json").read_text()))


def test_ship_multiskill_cli_dispatches_to_ship_policy(monkeypatch):
    import skillswitch.ship as ship

    monkeypatch.setenv("MUJOCO_GL", "egl")  # the command sets it; keep it from outliving the test
    calls = []
    monkeypatch.setattr(ship, "ship_policy", lambda kind, run, out, episodes, force, showcase_s:
                        calls.append((kind, run, out, episodes)) or {})
    assert main(["ship", "multiskill", "--run", "runs/ms", "--episodes", "3"]) == 0
    assert calls == [("multiskill", "runs/ms", "policies/multiskill", 3)]


def test_ship_multiskill_needs_a_multiskill_run(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    assert main(["ship", "multiskill", "--run", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "no multi-skill run" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert main(["eval", "switching", "--policy", str(policies_dir), "--x1", "6"]) == 2   # x1 past the default x2
    assert "x1 < x2" in capsys.readouterr().err


def test_both_evaluations_report_transitions_by_one_definition(policies_dir, capsys):
    for kind, policy in (("multiskill", policies_dir / "multiskill"), ("switching", policies_dir)):
        assert main(["eval", kind, "--policy", str(policy), "--episodes", "2", "--json"]) == 0
        transitions = json.loads(capsys.readouterr().out)["transitions"]
        assert {"count", "falls_within_2s", "peak_jerk_mean", "speed_drop_mean", "pitch_excursion_mean",
                "roll_excursion_mean", "pairs"} <= set(transitions)
        assert transitions["count"] == sum(transitions["pairs"].values())
    assert main(["eval", "switching", "--policy", str(policies_dir), "--episodes", "2"]) == 0
    assert "gait changes (debounced 0.20 s" in capsys.readouterr().out


def test_the_near_goal_probe_times_each_goal_against_a_there_and_back_trot():
    from skillswitch.evaluate.near_goals import format_near_goals, near_goal_probe, time_allowed_s
    from skillswitch.policies.multiskill import load_multiskill

    policy = load_multiskill(Path(__file__).resolve().parents[1] / "policies" / "multiskill")
    probe = near_goal_probe(policy, seed=5, distances_m=(0.6, 3.0), bearings_deg=(0, 180))
    assert probe["goals"] == 4 and probe["trot_speed"] == 0.8
    near, far = probe["by_distance"]
    assert near["time_allowed_s"] == pytest.approx(2 * 0.6 / 0.8 + 2) == time_allowed_s(0.6, 0.8)
    # ahead: 0.1 m to walk at 0.6 m; 2.5 m at 3 m, at the trot's 0.8 m/s or the mid band's bound (measured 2.24 s)
    assert near["time_s"][0] <= 0.5 and 1.5 <= far["time_s"][0] <= 4.0
    assert probe["reach_in_time"] == np.mean([t is not None and t <= row["time_allowed_s"]
                                              for row in probe["by_distance"] for t in row["time_s"]])
    assert probe["falls"] == 0.0 and "near goals: reach" in format_near_goals(probe)
