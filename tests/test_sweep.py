"""Objectives of goal episodes and the switch-distance landscape (`sweep-thresholds`)."""
import json

import numpy as np
import pytest
from test_multiskill_eval import gating_weights, save_experts

from skillswitch.cli import main
from skillswitch.errors import SkillswitchError
from skillswitch.evaluate.sweep import grid_pairs, parse_axis, parse_pairs, sweep_thresholds
from skillswitch.policies.composite import gating_inputs
from skillswitch.policies.multiskill import save_multiskill
from skillswitch.robot.constants import GRAVITY
from skillswitch.tasks.goal import GoalTask, goal_config
from skillswitch.tasks.objectives import OBJECTIVES, TIME_PER_WORK_S, EpisodeTotals
from skillswitch.tasks.runner import run


def test_episode_totals_are_the_sums_of_the_steps():
    task = GoalTask(goal_config(fallen_start_prob=0.0, normalized_goal_reward=True, episode_steps=30), num=3, seed=0)
    totals = EpisodeTotals(task)
    seen = {"r": np.zeros(3), "r_g": np.zeros(3), "r_e": np.zeros(3), "work": np.zeros(3), "falls": np.zeros(3),
            "arrived": np.full(3, 30.0), "t": 0}

    def add(step):
        totals.add(step)
        seen["t"] += 1
        first = (step.info["distance"] < 0.5) & (seen["arrived"] == 30.0) & (seen["t"] < 30)
        seen["arrived"][first] = seen["t"]
        seen["r"] += step.reward
        seen["r_g"] += step.info["components"]["r_g"]   # normalised: the task's own r_g
        seen["falls"] += step.info["components"]["fell"]
        seen["r_e"] += step.info["components"]["r_e"]
        s = step.state
        seen["work"] += np.abs(s.joint_torque * s.joint_vel).sum(axis=1) / 25.0

    rng = np.random.default_rng(0)
    run(task, lambda obs, t: rng.uniform(-0.5, 0.5, (3, 12)), 30, obs=task.reset(), on_step=add)
    v = totals.values()
    assert set(v) == set(OBJECTIVES)
    np.testing.assert_allclose(v["r"], seen["r"])
    np.testing.assert_allclose(v["r_g"], seen["r_g"])
    np.testing.assert_allclose(v["energy"], seen["work"])
    assert (v["energy"] > 0).all() and (v["r_g_raw"] > v["r_g"]).all()    # raw r_g: up to 8 + 4 cap^2 + 4 a step
    np.testing.assert_allclose(v["r_g_energy"], v["r_g"] - v["energy"] / (totals.mass * GRAVITY))
    np.testing.assert_allclose(v["cost_of_transport"], v["energy"] / (totals.mass * GRAVITY))   # moved under 1 m
    np.testing.assert_array_equal(v["fall_cost"], seen["falls"])
    np.testing.assert_allclose(v["time_to_goal"], seen["arrived"] / 25.0)   # never reached: the 1.2 s episode
    np.testing.assert_allclose(v["time_energy"], v["time_to_goal"] + TIME_PER_WORK_S * v["energy"] / (totals.mass * GRAVITY))
    c = task.config
    np.testing.assert_allclose(v["r_task"], c.weight_goal * seen["r_g"] + c.weight_rest * seen["r_e"]
                               - c.fall_penalty * seen["falls"])
    contact_term = v["r"] - v["r_task"]     # weight_contact r_f summed, r_f in [0, 1] a step
    assert ((contact_term >= 0) & (contact_term <= c.weight_contact * 30 + 1e-9)).all() and contact_term.max() > 0
    assert v["fall_cost"].sum() >= 1        # random actions of 0.5 knock these robots over


def test_time_to_goal_counts_the_steps_until_the_goal_is_first_reached():
    """Goals drawn within 0.3 m are reached on the first step; goals 9-10 m away are not reached in
    20 steps (0.8 s), which counts as the whole episode."""
    for reach, expected in ((0.3, 1 / 25), (10.0, 20 / 25)):
        task = GoalTask(goal_config(fallen_start_prob=0.0, goal_distance_max=reach, x1=0.1, x2=0.2, episode_steps=20),
                        num=4, seed=3)
        obs = task.reset()
        if reach > 1:
            task.goal_xy[:] = task.sim.state.base_pos[:, :2] + [9.5, 0.0]
        totals = EpisodeTotals(task)
        run(task, lambda o, t: np.zeros((4, 12)), 20, obs=obs, on_step=totals.add)
        np.testing.assert_allclose(totals.values()["time_to_goal"], expected)


@pytest.fixture(scope="module")
def observing_composite(tmp_path_factory):
    """A composite of random experts whose random gating network observes its thresholds."""
    root = tmp_path_factory.mktemp("sweep")
    experts = save_experts(root)
    inputs = len(gating_inputs(observe_thresholds=True))
    save_multiskill(root / "multiskill", gating_weights(np.random.default_rng(1), inputs=inputs), experts,
                    {"weighting": "product", "x1": 2.0, "x2": 4.0, "objective": "energy",
                     "goal_config": {"goal_distance_max": 6.0, "observe_thresholds": True, "episode_steps": 50}})
    return root / "multiskill"


def test_cells_share_their_episodes_and_pair_against_the_reference(observing_composite):
    pairs = [(1.0, 3.0), (0.5, 5.5), (1.0, 3.0)]
    result = sweep_thresholds(observing_composite, pairs, episodes=3, seed=4, reference=(0.5, 5.5),
                              progress_bar=False)
    assert result["objective"] == "energy" and result["higher_is_better"] is False   # the policy's own objective
    assert result["reference"] == [0.5, 5.5] and result["episodes"] == 3 and result["seed"] == 4
    first, ref, again = result["cells"]
    assert ref["paired_se"] == 0.0 and first["paired_se"] > 0
    assert first == again                                  # the same thresholds: the same episodes, the same numbers
    assert first["mean"] != ref["mean"]                    # other thresholds: the observing gating acts otherwise
    for cell in result["cells"]:
        assert set(cell) == {"x1", "x2", "mean", "paired_se", "goal_reach_rate", "fall_rate", "band_follow", "objectives"}
        assert cell["objectives"]["energy"] == cell["mean"] and set(cell["objectives"]) == set(OBJECTIVES)
        assert set(cell["band_follow"]) == {"near", "mid", "far"}
        assert all(v is None or 0.0 <= v <= 1.0 for v in cell["band_follow"].values())
    with pytest.raises(SkillswitchError, match="reference"):
        sweep_thresholds(observing_composite, pairs, 2, 0, reference=(2.0, 5.0), progress_bar=False)
    with pytest.raises(SkillswitchError, match="0 <= x1 < x2 <= 6"):
        sweep_thresholds(observing_composite, [(1.0, 7.0)], 2, 0, progress_bar=False)


def test_the_cli_writes_json_and_the_heatmap(observing_composite, tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep-thresholds", "--policy", str(observing_composite), "--x1", "0.5:1.5:2", "--x2", "2:4:2",
                 "--episodes", "2", "--seed", "1", "--objective", "r_g", "--out", str(out), "--json", "--quiet"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads((out / "sweep.json").read_text())
    assert [(c["x1"], c["x2"]) for c in printed["cells"]] == [(0.5, 2.0), (0.5, 4.0), (1.5, 2.0), (1.5, 4.0)]
    assert printed["objective"] == "r_g" and printed["higher_is_better"] is True
    from PIL import Image

    image = np.asarray(Image.open(out / "landscape.png").convert("L"))
    assert image.shape[0] > 300 and image.std() > 10      # a drawn figure, not a blank one


@pytest.mark.parametrize("argv, says", [
    (["--pairs", "1,2", "--x1", "0:1:2"], "either --pairs or --x1 and --x2"),
    (["--x1", "0:1:2"], "give the grid as --x1 A:B:N --x2 C:D:M"),
    (["--x1", "0:1", "--x2", "2:3:2"], "--x1 '0:1': expected START:STOP:COUNT"),
    (["--pairs", "1;2,3"], "expected \"x1,x2;x1,x2;...\""),
    (["--pairs", "3,2"], "needs 0 <= x1 < x2"),
    (["--pairs", "1,2", "--objective", "speed"], "invalid choice: 'speed'"),
])
def test_bad_sweeps_are_one_line_errors(observing_composite, capsys, argv, says):
    try:
        code = main(["sweep-thresholds", "--policy", str(observing_composite), "--episodes", "2", *argv])
    except SystemExit as stop:   # argparse's own errors
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2 and says in err and err.count("\n") == 1


def test_grid_and_list_parsing():
    assert grid_pairs(parse_axis("1:3:3", "x1"), parse_axis("2:4:2", "x2")) == [(1.0, 2.0), (1.0, 4.0), (2.0, 4.0),
                                                                                (3.0, 4.0)]
    assert parse_pairs("2,5; 1.99,7.33") == [(2.0, 5.0), (1.99, 7.33)]


def test_energetics_curves_and_their_crossings():
    from skillswitch.evaluate.energetics import MIN_WINDOWS, crossings, curve

    speeds = np.repeat([0.55, 0.65, 0.75], MIN_WINDOWS)
    cots = np.repeat([3.0, 2.0, 1.0], MIN_WINDOWS)
    c = curve(np.append(speeds, 1.95), np.append(cots, 9.0))      # one lone window at 1.95 m/s: no bin
    assert [(round(p["speed"], 2), p["cot"], p["windows"]) for p in c] == [(0.55, 3.0, 5), (0.65, 2.0, 5), (0.75, 1.0, 5)]
    flat = [{"speed": s, "cot": 1.5} for s in (0.55, 0.65, 0.75)]
    assert crossings(c, flat) == {"shared_speeds": [0.55, 0.75], "crossings": [pytest.approx(0.7)]}
    assert crossings(c, [{"speed": 2.05, "cot": 1.0}]) == {"shared_speeds": None, "crossings": []}


def test_the_energetics_command_writes_its_json_and_figure(tmp_path, random_experts_dir, capsys):
    assert main(["energetics", "--policy", str(random_experts_dir), "--episodes", "2", "--out", str(tmp_path / "e"),
                 "--json", "--quiet"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["gaits"]) == {"trot", "pace", "bound", "gallop"} and "composite" not in result
    assert set(result["switches"]) == {"trot->bound", "bound->gallop"}
    assert result == json.loads((tmp_path / "e" / "energetics.json").read_text())
    assert (tmp_path / "e" / "energetics.png").stat().st_size > 10_000
    assert main(["energetics", "--policy", str(tmp_path), "--quiet"]) == 2
    assert "no expert for trot, pace, bound, gallop" in capsys.readouterr().err


def test_discovery_on_a_fixed_composite_writes_and_continues_its_history(observing_composite, tmp_path, capsys):
    out = tmp_path / "discover"
    argv = ["discover-thresholds", "--policy", str(observing_composite), "--population", "4", "--eval-episodes", "2",
            "--seed", "3", "--out", str(out), "--quiet"]
    assert main([*argv, "--generations", "2"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["objective"] == "energy" and first["generation"] == 2
    history = json.loads((out / "cma_history.json").read_text())["generations"]
    assert len(history) == 2 and all(len(g["candidates"]) == 4 for g in history)
    # candidates of a generation share their episodes: the fitness is the composite's energy at each one's thresholds
    assert len({c[2] for c in history[0]["candidates"]}) > 1
    assert main([*argv, "--generations", "3"]) == 0     # the same command continues from the history
    longer = json.loads((out / "cma_history.json").read_text())["generations"]
    assert len(longer) == 3 and longer[:2] == history
    from PIL import Image

    assert np.asarray(Image.open(out / "cma_es.png").convert("L")).std() > 10
