"""ONNX export: every kind of saved policy runs in onnxruntime as it does in the numpy runtime."""
import json
from pathlib import Path

import numpy as np
import pytest

onnx = pytest.importorskip("onnx", reason="onnx is not installed (pip install 'skillswitch[export]')")
ort = pytest.importorskip("onnxruntime", reason="onnxruntime is not installed (pip install 'skillswitch[export]')")

from skillswitch.cli import main  # noqa: E402
from skillswitch.evaluate.multiskill import evaluation_goal_config  # noqa: E402
from skillswitch.evaluate.rollout import evaluation_config  # noqa: E402
from skillswitch.policies.estimator import OUTPUT_LAYOUT, load_estimator, save_estimator  # noqa: E402
from skillswitch.policies.multiskill import load_multiskill  # noqa: E402
from skillswitch.policies.saved import load_policy  # noqa: E402
from skillswitch.tasks.goal import GoalTask  # noqa: E402
from skillswitch.tasks.layout import ESTIMATOR_LAYOUT  # noqa: E402
from skillswitch.tasks.runner import run  # noqa: E402
from skillswitch.tasks.sensors import DEFAULT_NOISE, SensedTask  # noqa: E402
from skillswitch.tasks.skills import SkillTask  # noqa: E402

POLICIES = Path(__file__).resolve().parents[1] / "policies"


def recorded(task, act, steps=15):
    """The observations `act` met over `steps` steps of `task`."""
    seen = []
    run(task, lambda obs, t: (seen.append(obs), act(obs))[1], steps, obs=task.reset())
    return np.concatenate(seen)


def session(path):
    model = onnx.load(str(path))
    onnx.checker.check_model(model)
    return ort.InferenceSession(str(path)), {p.key: json.loads(p.value) for p in model.metadata_props}


def test_expert_export_matches_the_numpy_runtime(tmp_path):
    policy = load_policy(POLICIES / "gallop")
    obs = recorded(SkillTask(evaluation_config(policy, "gallop"), 3, seed=2), policy.act)
    assert main(["export", "--policy", str(POLICIES / "gallop"), "--format", "onnx", "--out", str(tmp_path / "g.onnx")]) == 0
    sess, meta = session(tmp_path / "g.onnx")
    action, mean, log_std = sess.run(["action", "mean", "log_std"], {"obs": obs})
    want_mean, want_log_std = policy.gaussian(obs)
    np.testing.assert_allclose(action, policy.act(obs), atol=1e-5)
    np.testing.assert_allclose(mean, want_mean, atol=1e-5)
    np.testing.assert_allclose(log_std, want_log_std, atol=1e-5)
    assert meta["observation_layout"] == policy.metadata["observation_layout"]
    assert meta["action_scale"] == policy.metadata["action"]["scale"] and meta["control_hz"] == 25
    assert len(meta["nominal_pose"]) == 12


def speed_commanded_composite(root: Path) -> Path:
    """A random composite over random experts whose trot takes a speed and a 2 rad/s turn command."""
    from conftest import write_random_experts

    from skillswitch.policies.composite import gating_inputs
    from skillswitch.policies.multiskill import expert_features, load_experts, save_multiskill

    write_random_experts(root, turning=("pace", "bound", "gallop"), speed_commanded=("trot",))
    experts = load_experts(root)
    rng, hidden = np.random.default_rng(2), 16
    inputs = len(gating_inputs(**expert_features(experts)))
    gating = {"w0": rng.normal(0, 0.3, (inputs, hidden)), "b0": np.zeros(hidden),
              "w1": rng.normal(0, 0.3, (hidden, 5)), "b1": np.zeros(5)}
    save_multiskill(root / "multiskill", {k: v.astype(np.float32) for k, v in gating.items()}, experts,
                    {"weighting": "product", "x1": 2.0, "x2": 4.0, "goal_config": {"goal_distance_max": 6.0}})
    return root / "multiskill"


@pytest.mark.parametrize("composite", ["shipped", "speed-commanded trot"])
def test_composite_export_is_one_graph_that_matches_the_numpy_runtime(tmp_path, composite):
    folder = POLICIES / "multiskill" if composite == "shipped" else speed_commanded_composite(tmp_path / "policies")
    policy = load_multiskill(folder)
    obs = recorded(GoalTask(evaluation_goal_config(policy), 4, seed=3), policy.act, steps=20)
    out = tmp_path / "ms.onnx"
    assert main(["export", "--policy", str(folder), "--out", str(out)]) == 0
    sess, meta = session(out)
    action, mean, log_std, weights = sess.run(["action", "mean", "log_std", "weights"], {"obs": obs})
    want_mean, want_log_std, want_weights = policy.gaussian(obs)
    np.testing.assert_allclose(action, np.tanh(want_mean), atol=1e-5)
    np.testing.assert_allclose(mean, want_mean, atol=1e-5)
    np.testing.assert_allclose(log_std, want_log_std, atol=1e-5)
    np.testing.assert_allclose(weights, want_weights, atol=1e-5)
    assert meta["expert_sha256"] == {n: r["sha256"] for n, r in policy.metadata["experts"].items()}
    assert meta["gating_input"] == list(policy.gating_input) and "softmax" in meta["composition"]


def test_estimator_export_matches_the_numpy_runtime(tmp_path):
    rng = np.random.default_rng(0)
    sizes = (ESTIMATOR_LAYOUT.dim, 32, 32, 3)
    weights = {}
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        weights[f"w{i}"] = rng.normal(0, 0.3, (a, b)).astype(np.float32)
        weights[f"b{i}"] = rng.normal(0, 0.1, b).astype(np.float32)
    norm = {"input_mean": rng.normal(size=66).tolist(), "input_std": rng.uniform(0.5, 2, 66).tolist(),
            "output_mean": [0.5, 0.0, 0.0], "output_std": [0.7, 0.2, 0.1]}
    save_estimator(tmp_path / "est", weights, {"input_layout": ESTIMATOR_LAYOUT.to_list(), "output_layout": OUTPUT_LAYOUT,
                                               "hidden": [32, 32], "normalisation": norm})
    estimator = load_estimator(tmp_path / "est")
    policy = load_policy(POLICIES / "trot")
    task = SensedTask(SkillTask(evaluation_config(policy, "trot"), 3, seed=4), DEFAULT_NOISE, seed=0)
    inputs = []
    run(task, lambda obs, t: (inputs.append(task.estimator_input()), policy.act(obs))[1], 15, obs=task.reset())
    x = np.concatenate(inputs)
    assert main(["export", "--policy", str(tmp_path / "est")]) == 0
    sess, meta = session(tmp_path / "est" / "estimator.onnx")
    np.testing.assert_allclose(sess.run(["velocity"], {"x": x})[0], estimator(x), atol=1e-5)
    assert meta["input_layout"] == ESTIMATOR_LAYOUT.to_list()


def test_export_of_a_folder_without_a_policy_is_one_line(tmp_path, capsys):
    assert main(["export", "--policy", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == (f"skillswitch: error: {tmp_path} holds no policy.json, multiskill.json or "
                                               "estimator.json")
