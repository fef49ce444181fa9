"""`skillswitch export --format onnx`: a saved expert, composite or velocity estimator as one ONNX graph.

Graphs are built with `onnx.helper` from the same weights the numpy runtime reads, and
compute what it computes (float32, batch dimension `N`):

* expert (`policy.json`): obs -> MLP -> mean | log_std (clipped), action = tanh(mean);
* composite (`multiskill.json`): one graph: the gating network on its observation indices,
  softmax, every expert on its own indices, the MCP product of their Gaussians
  (`policies.mcp`, with the composite's weighting), action = tanh(mean), and the weights;
* estimator (`estimator.json`): the normalised MLP, velocity in the heading frame.

The model's metadata_props carry what a robot needs besides the graph (JSON values): the
observation layout, action scale and nominal pose, the control rate, the expert hashes and
the composition formula.  onnx is an optional dependency (`pip install skillswitch[export]`).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.npzio import write_bytes_atomic

OPSET = 17
FORMATS = ("onnx",)


def _onnx():
    try:
        import onnx
    except ImportError:
        raise SkillswitchError("export needs the onnx package: pip install 'skillswitch[export]'") from None
    return onnx


class _Graph:
    """Nodes and initializers of one graph, each output named in order."""

    def __init__(self):
        self.onnx = _onnx()
        self.nodes, self.initializers, self.count = [], [], 0

    def name(self, stem: str) -> str:
        self.count += 1
        return f"{stem}_{self.count}"

    def const(self, array, dtype=np.float32) -> str:
        name = self.name("c")
        self.initializers.append(self.onnx.numpy_helper.from_array(np.asarray(array, dtype=dtype), name))
        return name

    def op(self, op_type: str, *inputs: str, out: str | None = None, **attrs) -> str:
        out = out or self.name(op_type.lower())
        self.nodes.append(self.onnx.helper.make_node(op_type, list(inputs), [out], **attrs))
        return out

    def columns(self, x: str, indices) -> str:
        return self.op("Gather", x, self.const(np.asarray(indices), np.int64), axis=1)

    def slice(self, x: str, start: int, stop: int) -> str:
        return self.op("Slice", x, self.const([start], np.int64), self.const([stop], np.int64), self.const([1], np.int64))

    def mlp(self, x: str, weights) -> str:
        """`policies.gaussian.mlp_forward`: ReLU between layers, none after the last."""
        n_layers = sum(1 for k in weights if k.startswith("w"))
        for i in range(n_layers):
            x = self.op("Add", self.op("MatMul", x, self.const(weights[f"w{i}"])), self.const(weights[f"b{i}"]))
            if i < n_layers - 1:
                x = self.op("Relu", x)
        return x

    def gaussian(self, x: str, weights, act_dim: int) -> tuple[str, str]:
        """`policies.gaussian.numpy_actor_forward`: (pre-tanh mean, clipped log-std)."""
        out = self.mlp(x, weights)
        log_std = self.op("Clip", self.slice(out, act_dim, 2 * act_dim), self.const(weights["log_std_min"]),
                          self.const(weights["log_std_max"]))
        return self.slice(out, 0, act_dim), log_std

    def model(self, inputs: dict[str, int], outputs: dict[str, tuple[str, int]], doc: str, metadata: dict):
        helper, f32 = self.onnx.helper, self.onnx.TensorProto.FLOAT
        for name, (node_out, _) in outputs.items():
            self.op("Identity", node_out, out=name)
        graph = helper.make_graph(self.nodes, "skillswitch", [helper.make_tensor_value_info(n, f32, ["N", d])
                                                              for n, d in inputs.items()],
                                  [helper.make_tensor_value_info(n, f32, ["N", d]) for n, (_, d) in outputs.items()],
                                  self.initializers)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="skillswitch",
                                  doc_string=doc)
        model.ir_version = 8
        helper.set_model_props(model, {k: json.dumps(v) for k, v in metadata.items()})
        self.onnx.checker.check_model(model)
        return model


def _common_metadata(kind: str, **extra) -> dict:
    from skillswitch import __version__
    from skillswitch.robot.constants import CONTROL_HZ, JOINT_NAMES, NOMINAL_POSE

    return {"skillswitch_kind": kind, "code_version": __version__, "control_hz": CONTROL_HZ,
            "joint_names": list(JOINT_NAMES), "nominal_pose": NOMINAL_POSE.tolist(),
            "action_mapping": "q_desired = clip(nominal_pose + action_scale * action, joint_lower, joint_upper)", **extra}


def expert_model(policy):
    """A `policies.saved.SavedPolicy` as an ONNX model: obs -> action, mean, log_std."""
    meta, act_dim = policy.metadata, policy.metadata["act_dim"]
    g = _Graph()
    mean, log_std = g.gaussian("obs", policy.weights, act_dim)
    return g.model({"obs": meta["obs_dim"]},
                   {"action": (g.op("Tanh", mean), act_dim), "mean": (mean, act_dim), "log_std": (log_std, act_dim)},
                   f"skillswitch expert {policy.skill}",
                   _common_metadata("expert", skill=policy.skill, observation_layout=meta["observation_layout"],
                                    action_scale=meta["action"]["scale"], gait=meta.get("gait"),
                                    outputs="action = tanh(mean); the policy's Gaussian is [mean | log_std]"))


def composite_model(policy):
    """A `policies.multiskill.MultiSkillPolicy` as one ONNX graph: obs -> action, mean, log_std, weights."""
    from skillswitch.policies.composite import composition_formula
    from skillswitch.policies.multiskill import expert_features
    from skillswitch.tasks.goal import EXPERTS, goal_layout

    features = expert_features(policy.experts)
    layout = goal_layout(**features, observe_thresholds=policy.observes_thresholds)
    act_dim = 12
    g = _Graph()
    weights = g.op("Softmax", g.mlp(g.columns("obs", policy.gating_input), policy.gating), axis=-1)
    terms, means = [], []
    for k, (name, idx) in enumerate(zip(EXPERTS, policy.expert_inputs)):
        mean, log_std = g.gaussian(g.columns("obs", idx), policy.experts[name].weights, act_dim)
        scale = -2.0 if policy.weighting == "product" else -1.0     # w_k / sigma_k^2, or the paper's w_k / sigma_k
        terms.append(g.op("Mul", g.slice(weights, k, k + 1), g.op("Exp", g.op("Mul", log_std, g.const(scale)))))
        means.append(mean)
    total, weighted = terms[0], g.op("Mul", terms[0], means[0])
    for term, mean in zip(terms[1:], means[1:]):
        total = g.op("Add", total, term)
        weighted = g.op("Add", weighted, g.op("Mul", term, mean))
    mean = g.op("Div", weighted, total)
    log_std = g.op("Mul", g.op("Log", total), g.const(0.5 if policy.weighting == "product" else 1.0))
    log_std = g.op("Neg", log_std)
    goal = policy.metadata.get("goal_config", {})
    return g.model({"obs": layout.dim},
                   {"action": (g.op("Tanh", mean), act_dim), "mean": (mean, act_dim), "log_std": (log_std, act_dim),
                    "weights": (weights, len(EXPERTS))},
                   "skillswitch multi-skill composite",
                   _common_metadata("composite", observation_layout=layout.to_list(), experts=list(EXPERTS),
                                    expert_sha256={n: r["sha256"] for n, r in policy.metadata["experts"].items()},
                                    gating_input=list(policy.gating_input),
                                    expert_inputs={n: list(i) for n, i in zip(EXPERTS, policy.expert_inputs)},
                                    weighting=policy.weighting, composition=composition_formula(policy.weighting),
                                    action_scale=list(goal.get("action_scale", (0.6, 1.2, 0.9))) * 4,
                                    x1=policy.metadata.get("x1"), x2=policy.metadata.get("x2"),
                                    clocks=goal.get("clocks"), goal_distance_max=goal.get("goal_distance_max")))


def estimator_model(estimator):
    """A `policies.estimator.VelocityEstimator` as an ONNX model: x -> velocity."""
    from skillswitch.policies.estimator import NORMALISATION

    meta = estimator.metadata
    norm = {k: np.asarray(meta["normalisation"][k], np.float32) for k in NORMALISATION}
    g = _Graph()
    z = g.op("Div", g.op("Sub", "x", g.const(norm["input_mean"])), g.const(norm["input_std"]))
    v = g.op("Add", g.op("Mul", g.mlp(z, estimator.weights), g.const(norm["output_std"])), g.const(norm["output_mean"]))
    return g.model({"x": len(norm["input_mean"])}, {"velocity": (v, 3)}, "skillswitch velocity estimator",
                   _common_metadata("estimator", input_layout=meta["input_layout"], output_layout=meta["output_layout"],
                                    formula=meta.get("formula"), data=meta.get("data", {}).get("policies")))


def export(policy: str | os.PathLike, fmt: str = "onnx", out: str | os.PathLike | None = None) -> Path:
    """Write the saved policy, composite or estimator in folder `policy` as `out` (default: policy/<kind>.onnx)."""
    if fmt not in FORMATS:
        raise SkillswitchError(f"unknown export format {fmt!r}; valid: {', '.join(FORMATS)}")
    folder = Path(policy)
    if (folder / "multiskill.json").is_file():
        from skillswitch.policies.multiskill import load_multiskill

        model, stem = composite_model(load_multiskill(folder)), "multiskill"
    elif (folder / "estimator.json").is_file():
        from skillswitch.policies.estimator import load_estimator

        model, stem = estimator_model(load_estimator(folder)), "estimator"
    elif (folder / "policy.json").is_file():
        from skillswitch.policies.saved import load_policy

        model, stem = expert_model(load_policy(folder)), "policy"
    else:
        raise SkillswitchError(f"{folder} holds no policy.json, multiskill.json or estimator.json")
    out = Path(out) if out is not None else folder / f"{stem}.onnx"
    write_bytes_atomic(out, model.SerializeToString())
    return out
