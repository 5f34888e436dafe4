#!/usr/bin/python3
"""An ONNX reference for heft's tests, independent of heft's own reader.

Debian 12's python3-onnx (1.12) parses models and checks them but has no
onnx.reference evaluator, so this evaluates the ops heft's policies use
(Sub, Div, Clip, Gemm, MatMul, Add, Elu, Concat, Identity, Constant) with
numpy, node by node, in float32.

  onnx_reference.py check MODEL INPUTS OUTPUTS
      INPUTS: float32 rows of the model's input width (raw, little endian);
      OUTPUTS: heft's actions for them. Prints "max_abs_error=E rows=R" and
      exits 1 if E > 1e-5. Runs onnx.checker on models of IR <= 8.
  onnx_reference.py make-peer DIR
      Writes DIR/policy.onnx and DIR/policy.onnx.data: a peer-style G1
      tracking policy (opset 18, IR 10, external weights, a Sub/Div
      normalizer, Gemm layers [512, 256, 128] with Elu, input obs [1, 154],
      output actions [1, 29], BeyondMimic-style metadata), seeded weights.
  onnx_reference.py make-probe DIR
      DIR/probe.onnx: a peer-style G1 model (154 inputs, 29 actions, one
      Elu between two Gemm layers) whose actions are exactly its inputs 0..28
      (the reference joint positions of BeyondMimic's observation) and then
      58..66 (the anchor orientation and the base angular velocity) in
      actions 0..8 of probe_ori.onnx; and DIR/deploy.yaml, the same
      deployment as a unitree_rl_lab-style deploy.yaml.
  onnx_reference.py make-variants DIR
      DIR/matmul_add_constants.onnx and DIR/motion_exporter.onnx: the other
      constructs heft reads (variant_models below).
  onnx_reference.py make-bad DIR KIND
      A small peer-style model with one defect: relu (an unsupported op),
      elu-alpha, double (a float64 initializer), opset-19.
"""
import os
import sys

import numpy as np
import onnx
from onnx import helper, numpy_helper, TensorProto

G1_JOINTS = [
    "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint", "left_knee_joint",
    "left_ankle_pitch_joint", "left_ankle_roll_joint", "right_hip_pitch_joint", "right_hip_roll_joint",
    "right_hip_yaw_joint", "right_knee_joint", "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint", "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint", "left_shoulder_yaw_joint", "left_elbow_joint", "left_wrist_roll_joint",
    "left_wrist_pitch_joint", "left_wrist_yaw_joint", "right_shoulder_pitch_joint", "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint", "right_elbow_joint", "right_wrist_roll_joint", "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
]


def attrs(node):
    return {a.name: helper.get_attribute_value(a) for a in node.attribute}


def evaluate(model, x):
    """The graph's "actions" output (or its only one) for observation x; any
    other input (a peer exporter's time_step) is fed zeros."""
    g = model.graph
    env = {}
    for t in g.initializer:
        a = numpy_helper.to_array(t)
        env[t.name] = a.astype(np.float32) if a.dtype.kind == "f" else a
    inputs = [i for i in g.input if i.name not in env]
    env[inputs[0].name] = x.astype(np.float32)
    for i in inputs[1:]:
        dims = [d.dim_value or 1 for d in i.type.tensor_type.shape.dim]
        env[i.name] = np.zeros(dims, dtype=onnx.mapping.TENSOR_TYPE_TO_NP_TYPE[i.type.tensor_type.elem_type])
    for n in g.node:
        a = attrs(n)
        i = [env[name] if name else None for name in n.input]
        op = n.op_type
        if op == "Constant":
            if "value" in a:
                y = numpy_helper.to_array(a["value"]).astype(np.float32)
            elif "value_float" in a:
                y = np.float32(a["value_float"])
            else:
                y = np.array(a["value_floats"], np.float32)
        elif op == "Identity":
            y = i[0]
        elif op == "Sub":
            y = i[0] - i[1]
        elif op == "Div":
            y = i[0] / i[1]
        elif op == "Add":
            y = i[0] + i[1]
        elif op == "Clip":
            y = np.clip(i[0], i[1], i[2])
        elif op == "MatMul":
            y = i[0] @ i[1]
        elif op == "Gemm":
            assert a.get("transA", 0) == 0
            b = i[1].T if a.get("transB", 0) else i[1]
            y = a.get("alpha", 1.0) * (i[0] @ b)
            if len(i) > 2 and i[2] is not None:
                y = y + a.get("beta", 1.0) * i[2]
        elif op == "Elu":
            alpha = np.float32(a.get("alpha", 1.0))
            y = np.where(i[0] > 0, i[0], alpha * np.expm1(i[0]))
        elif op == "Concat":
            y = np.concatenate(i, axis=a.get("axis", 0))
        elif op == "Gather":
            y = np.take(i[0], i[1].astype(np.int64), axis=a.get("axis", 0))
            env[n.output[0]] = y
            continue
        else:
            raise SystemExit(f"onnx_reference: op {op} is not evaluated here")
        env[n.output[0]] = y.astype(np.float32)
    names = [o.name for o in g.output]
    return env["actions" if "actions" in names else names[0]]


def check(model_path, inputs_path, outputs_path):
    model = onnx.load(model_path)  # reads external data beside the model
    if model.ir_version <= 8:
        onnx.checker.check_model(model)
    width = [i for i in model.graph.input if i.name not in {t.name for t in model.graph.initializer}][0] \
        .type.tensor_type.shape.dim[-1].dim_value
    x = np.fromfile(inputs_path, dtype="<f4").reshape(-1, width)
    heft = np.fromfile(outputs_path, dtype="<f4").reshape(x.shape[0], -1)
    ref = np.concatenate([evaluate(model, x[r:r + 1]) for r in range(x.shape[0])])
    err = float(np.max(np.abs(ref - heft)))
    print(f"max_abs_error={err:.3g} rows={x.shape[0]} opset={model.opset_import[0].version} ir={model.ir_version}")
    return 0 if err <= 1e-5 else 1


def add_metadata(model, actions, kp, kd, scale):
    """BeyondMimic's metadata keys: comma-separated lists in joint order."""
    meta = {
        "joint_names": ",".join(G1_JOINTS[:actions]),
        "joint_stiffness": ",".join([kp] * actions),
        "joint_damping": ",".join([kd] * actions),
        "default_joint_pos": ",".join(["0.0"] * actions),
        "action_scale": ",".join([scale] * actions),
        "observation_names": "command,motion_anchor_ori_b,base_ang_vel,joint_pos,joint_vel,actions",
        "anchor_body_name": "torso_link",
    }
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v


def peer_model(sizes, seed, opset=18, ir=10, act="Elu", alpha=1.0, dtype=np.float32):
    rng = np.random.default_rng(seed)
    obs, actions = sizes[0], sizes[-1]
    inits = [
        numpy_helper.from_array(rng.normal(0, 0.5, (1, obs)).astype(dtype), "normalizer.mean"),
        numpy_helper.from_array((rng.uniform(0.2, 2.0, (1, obs)) + 0.01).astype(np.float32), "normalizer.std"),
    ]
    nodes = [helper.make_node("Sub", ["obs", "normalizer.mean"], ["centered"], name="/normalizer/Sub"),
             helper.make_node("Div", ["centered", "normalizer.std"], ["normalized"], name="/normalizer/Div")]
    x = "normalized"
    for k in range(len(sizes) - 1):
        w = rng.normal(0, 1.0 / np.sqrt(sizes[k]), (sizes[k + 1], sizes[k])).astype(np.float32)
        b = rng.normal(0, 0.1, sizes[k + 1]).astype(np.float32)
        inits += [numpy_helper.from_array(w, f"actor.{2 * k}.weight"), numpy_helper.from_array(b, f"actor.{2 * k}.bias")]
        last = k == len(sizes) - 2
        y = "actions" if last else f"/actor/{2 * k}/Gemm_output_0"
        nodes.append(helper.make_node("Gemm", [x, f"actor.{2 * k}.weight", f"actor.{2 * k}.bias"], [y],
                                      name=f"/actor/{2 * k}/Gemm", alpha=1.0, beta=1.0, transB=1))
        x = y
        if not last:
            z = f"/actor/{2 * k + 1}/{act}_output_0"
            kw = {"alpha": alpha} if act == "Elu" else {}
            nodes.append(helper.make_node(act, [x], [z], name=f"/actor/{2 * k + 1}/{act}", **kw))
            x = z
    graph = helper.make_graph(nodes, "main_graph",
                              [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, obs])],
                              [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, actions])],
                              initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)], producer_name="pytorch")
    model.ir_version = ir
    add_metadata(model, actions, kp="40.2", kd="2.56", scale="0.25")
    return model


def probe_model(picks, obs=154, actions=29, shift=100.0):
    """actions[k] = sum of obs[i] for i in picks[k] (an int or a list):
    Elu(x + shift) - shift is x wherever x > -shift, so two Gemm layers with
    an Elu between pass inputs through."""
    w1 = np.zeros((actions, obs), np.float32)
    for k, pick in enumerate(picks):
        for i in (pick if isinstance(pick, list) else [pick]):
            w1[k, i] = 1.0
    inits = [numpy_helper.from_array(w1, "actor.0.weight"),
             numpy_helper.from_array(np.full(actions, shift, np.float32), "actor.0.bias"),
             numpy_helper.from_array(np.eye(actions, dtype=np.float32), "actor.2.weight"),
             numpy_helper.from_array(np.full(actions, -shift, np.float32), "actor.2.bias")]
    nodes = [helper.make_node("Gemm", ["obs", "actor.0.weight", "actor.0.bias"], ["h"], name="/actor/0/Gemm", transB=1),
             helper.make_node("Elu", ["h"], ["e"], name="/actor/1/Elu"),
             helper.make_node("Gemm", ["e", "actor.2.weight", "actor.2.bias"], ["actions"], name="/actor/2/Gemm",
                              transB=1)]
    graph = helper.make_graph(nodes, "main_graph",
                              [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, obs])],
                              [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, actions])],
                              initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)], producer_name="pytorch")
    model.ir_version = 10
    add_metadata(model, actions, kp="99.1", kd="6.3", scale="1.0")
    return model


DEPLOY_YAML = """# A unitree_rl_lab-style deploy.yaml (what heft reads of it)
joint_ids_map: [{ids}]
step_dt: 0.02
stiffness: [{kp}]
damping: [{kd}]
default_joint_pos: [{zeros}]
commands:
  motion: {{}}
actions:
  JointPositionAction:
    clip: null
    joint_names: [.*]
    scale: 1.0
    offset: [{zeros}]
observations:
  motion_command: {{params: {{}}, clip: null, scale: null, history_length: 1}}
  motion_anchor_ori_b: {{clip: null, scale: null, history_length: 1}}
  base_ang_vel: {{clip: null, scale: [1.0, 1.0, 1.0], history_length: 1}}
  joint_pos_rel: {{clip: null, scale: null, history_length: 1}}
  joint_vel_rel: {{clip: null, scale: null, history_length: 1}}
  last_action: {{clip: null, scale: null, history_length: 1}}
"""


def variant_models(seed=7, obs=20, hidden=16, actions=6):
    """Graphs heft must read besides the plain Gemm chain, each with a
    different construct (its name says which)."""
    rng = np.random.default_rng(seed)
    w1 = rng.normal(0, 0.4, (obs, hidden)).astype(np.float32)  # MatMul: [in, out]
    b1 = rng.normal(0, 0.1, hidden).astype(np.float32)
    w2 = rng.normal(0, 0.4, (hidden, actions)).astype(np.float32)  # Gemm transB=0: [in, out]
    b2 = rng.normal(0, 0.1, actions).astype(np.float32)
    mean = rng.normal(0, 0.5, obs).astype(np.float32)
    out = {}

    # MatMul + Add(bias first), a scalar Sub from a Constant value_float, a
    # Div by a Constant tensor, Identity on an initializer, Gemm transB=0,
    # and IR 3's initializers listed as graph inputs.
    inits = [numpy_helper.from_array(w1, "w1"), numpy_helper.from_array(b1, "b1"),
             numpy_helper.from_array(w2, "w2"), numpy_helper.from_array(b2, "b2")]
    nodes = [
        helper.make_node("Constant", [], ["mu"], name="mu", value_float=0.25),
        helper.make_node("Constant", [], ["sd"], name="sd",
                         value=numpy_helper.from_array(rng.uniform(0.5, 2, (1, obs)).astype(np.float32), "sd")),
        helper.make_node("Sub", ["obs", "mu"], ["c"], name="sub"),
        helper.make_node("Div", ["c", "sd"], ["n"], name="div"),
        helper.make_node("Identity", ["w1"], ["w1_id"], name="w1_identity"),
        helper.make_node("MatMul", ["n", "w1_id"], ["m1"], name="matmul"),
        helper.make_node("Add", ["b1", "m1"], ["h1"], name="add"),
        helper.make_node("Elu", ["h1"], ["e1"], name="elu"),
        helper.make_node("Gemm", ["e1", "w2", "b2"], ["actions"], name="gemm", transB=0),
    ]
    graph = helper.make_graph(
        nodes, "variants",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", obs])] +
        [helper.make_tensor_value_info(t.name, TensorProto.FLOAT, list(t.dims)) for t in inits],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", actions])], initializer=inits)
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    m.ir_version = 3
    out["matmul_add_constants"] = m

    # A motion-tracking export as BeyondMimic's and mjlab's exporters write
    # it: a time_step input and the embedded motion's frame as extra
    # outputs beside the actions (a Gather heft need not read).
    motion = rng.normal(0, 1, (50, actions)).astype(np.float32)
    inits = [numpy_helper.from_array(mean.reshape(1, obs), "mean"),
             numpy_helper.from_array(w1.T.copy(), "actor.0.weight"), numpy_helper.from_array(b1, "actor.0.bias"),
             numpy_helper.from_array(w2.T.copy(), "actor.2.weight"), numpy_helper.from_array(b2, "actor.2.bias"),
             numpy_helper.from_array(motion, "motion.joint_pos")]
    nodes = [
        helper.make_node("Sub", ["obs", "mean"], ["n"], name="/normalizer/Sub"),
        helper.make_node("Gemm", ["n", "actor.0.weight", "actor.0.bias"], ["h"], name="/actor/0/Gemm", transB=1),
        helper.make_node("Elu", ["h"], ["e"], name="/actor/1/Elu"),
        helper.make_node("Gemm", ["e", "actor.2.weight", "actor.2.bias"], ["actions"], name="/actor/2/Gemm",
                         transB=1),
        helper.make_node("Gather", ["motion.joint_pos", "time_step"], ["joint_pos"], name="/Gather", axis=0),
    ]
    graph = helper.make_graph(
        nodes, "main_graph",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, obs]),
         helper.make_tensor_value_info("time_step", TensorProto.INT64, [1])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, actions]),
         helper.make_tensor_value_info("joint_pos", TensorProto.FLOAT, [1, actions])], initializer=inits)
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)], producer_name="pytorch")
    m.ir_version = 10
    out["motion_exporter"] = m
    return out


def save_external(model, path):
    onnx.save_model(model, path, save_as_external_data=True, all_tensors_to_one_file=True,
                    location=os.path.basename(path) + ".data", size_threshold=1024)


def main(argv):
    if len(argv) == 5 and argv[1] == "check":
        return check(argv[2], argv[3], argv[4])
    if len(argv) == 3 and argv[1] == "make-peer":
        save_external(peer_model([154, 512, 256, 128, 29], seed=154), os.path.join(argv[2], "policy.onnx"))
        return 0
    if len(argv) == 3 and argv[1] == "make-variants":
        for name, model in variant_models().items():
            save_external(model, os.path.join(argv[2], name + ".onnx"))
        return 0
    if len(argv) == 3 and argv[1] == "make-probe":
        onnx.save_model(probe_model(list(range(29))), os.path.join(argv[2], "probe.onnx"))
        onnx.save_model(probe_model(list(range(58, 67)) + [0] * 20), os.path.join(argv[2], "probe_ori.onnx"))
        ids, kp, kd = ", ".join(str(i) for i in range(29)), ", ".join(["99.1"] * 29), ", ".join(["6.3"] * 29)
        with open(os.path.join(argv[2], "deploy.yaml"), "w") as f:
            f.write(DEPLOY_YAML.format(ids=ids, kp=kp, kd=kd, zeros=", ".join(["0.0"] * 29)))
        # The reference joint velocities (the command's second half).
        onnx.save_model(probe_model(list(range(29, 58))), os.path.join(argv[2], "probe_vel.onnx"))
        # joint_pos_rel at scale 0.5 around a default pose of 0.1 rad, and
        # the previous actions with a history of 2, oldest first: actions =
        # joint_pos_rel + the action two steps back.
        hist = probe_model([[j, 29 + j] for j in range(29)], obs=87)
        for e in hist.metadata_props:
            if e.key == "observation_names":
                e.value = "joint_pos_rel,last_action"
        onnx.save_model(hist, os.path.join(argv[2], "probe_hist.onnx"))
        with open(os.path.join(argv[2], "deploy_hist.yaml"), "w") as f:
            f.write(DEPLOY_YAML.format(ids=ids, kp=kp, kd=kd, zeros=", ".join(["0.1"] * 29)).split("observations:")[0])
            f.write("observations:\n  joint_pos_rel: {scale: 0.5, history_length: 1}\n"
                    "  last_action: {history_length: 2}\n")
        return 0
    if len(argv) == 4 and argv[1] == "make-bad":
        kind = argv[3]
        kw = {"relu": {"act": "Relu"}, "elu-alpha": {"alpha": 0.5}, "double": {"dtype": np.float64},
              "opset-19": {"opset": 19}}[kind]
        save_external(peer_model([12, 16, 5], seed=5, **kw), os.path.join(argv[2], kind + ".onnx"))
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
