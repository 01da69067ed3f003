#!/usr/bin/env python3
"""Converts a Darknet YOLOv3-tiny (cfg + weights) into an ONNX graph.

Usage: darknet2onnx.py MODEL.cfg MODEL.weights OUT.onnx

The graph takes `images` (float32, 1x3xHxW, RGB in [0, 1], letterboxed) and
returns the raw head tensors `head_13` and `head_26` (1 x anchors*(5+classes)
x G x G); decoding (sigmoid, anchors, NMS) happens in MARS. Batch norm is
folded into the convolutions the way Darknet normalises:
(x - mean) / (sqrt(var) + 1e-6) * scale + bias.

Supported layers: convolutional (leaky or linear, with or without batch
norm), maxpool (stride 2, and the 2x2 stride 1 that keeps 13x13 with padding
(0, 0, 1, 1)), route (one or two layers), upsample (nearest) and yolo.
"""

import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


def parse_cfg(path):
    sections = []
    with open(path) as f:
        for raw in f:
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            if line.startswith("["):
                sections.append({"type": line[1:-1].strip()})
            else:
                key, value = line.split("=", 1)
                sections[-1][key.strip()] = value.strip()
    if not sections or sections[0]["type"] != "net":
        raise SystemExit(f"{path}: the first section must be [net]")
    return sections[0], sections[1:]


def read_weights(path):
    with open(path, "rb") as f:
        major, minor, _revision = np.frombuffer(f.read(12), dtype=np.int32)
        seen_bytes = 8 if major * 10 + minor >= 2 else 4
        f.read(seen_bytes)
        return np.frombuffer(f.read(), dtype=np.float32)


def main(cfg_path, weights_path, out_path):
    net, layers = parse_cfg(cfg_path)
    width, height, channels = int(net["width"]), int(net["height"]), int(net["channels"])
    weights = read_weights(weights_path)
    pos = 0

    def take(n):
        nonlocal pos
        if pos + n > weights.size:
            raise SystemExit(f"{weights_path}: ran out of weights at offset {pos} (need {n} more)")
        out = weights[pos : pos + n]
        pos += n
        return out

    nodes, inits, outputs = [], [], []
    names = []  # output tensor name of each layer
    chans = []  # output channels of each layer
    sizes = []  # output spatial size (h, w) of each layer
    prev, prev_c, prev_hw = "images", channels, (height, width)
    heads = 0
    for i, layer in enumerate(layers):
        kind = layer["type"]
        name = f"l{i}"
        if kind == "convolutional":
            filters = int(layer["filters"])
            size = int(layer["size"])
            stride = int(layer["stride"])
            pad = size // 2 if int(layer.get("pad", 0)) else 0
            bn = int(layer.get("batch_normalize", 0))
            if bn:
                beta = take(filters)
                scale = take(filters)
                mean = take(filters)
                var = take(filters)
            else:
                bias = take(filters)
            w = take(filters * prev_c * size * size).reshape(filters, prev_c, size, size).copy()
            if bn:
                k = scale / (np.sqrt(var) + 1e-6)
                w = w * k[:, None, None, None]
                bias = beta - mean * k
            inits.append(numpy_helper.from_array(w.astype(np.float32), f"{name}_w"))
            inits.append(numpy_helper.from_array(np.asarray(bias, dtype=np.float32), f"{name}_b"))
            conv_out = f"{name}_conv"
            nodes.append(
                helper.make_node(
                    "Conv",
                    [prev, f"{name}_w", f"{name}_b"],
                    [conv_out],
                    kernel_shape=[size, size],
                    strides=[stride, stride],
                    pads=[pad, pad, pad, pad],
                )
            )
            act = layer.get("activation", "linear")
            if act == "leaky":
                nodes.append(helper.make_node("LeakyRelu", [conv_out], [name], alpha=0.1))
            elif act == "linear":
                nodes.append(helper.make_node("Identity", [conv_out], [name]))
            else:
                raise SystemExit(f"layer {i}: activation {act} is not supported")
            out_c = filters
            out_hw = ((prev_hw[0] + 2 * pad - size) // stride + 1, (prev_hw[1] + 2 * pad - size) // stride + 1)
        elif kind == "maxpool":
            size = int(layer["size"])
            stride = int(layer["stride"])
            if stride == 1:
                pads = [0, 0, size - 1, size - 1]
                out_hw = prev_hw
            else:
                pads = [0, 0, 0, 0]
                out_hw = (prev_hw[0] // stride, prev_hw[1] // stride)
            nodes.append(
                helper.make_node(
                    "MaxPool", [prev], [name], kernel_shape=[size, size], strides=[stride, stride], pads=pads
                )
            )
            out_c = prev_c
        elif kind == "route":
            refs = [int(x) for x in layer["layers"].split(",")]
            refs = [r if r >= 0 else i + r for r in refs]
            if len(refs) == 1:
                nodes.append(helper.make_node("Identity", [names[refs[0]]], [name]))
            else:
                nodes.append(helper.make_node("Concat", [names[r] for r in refs], [name], axis=1))
            out_c = sum(chans[r] for r in refs)
            out_hw = sizes[refs[0]]
        elif kind == "upsample":
            stride = int(layer["stride"])
            scales = f"{name}_scales"
            inits.append(numpy_helper.from_array(np.array([1, 1, stride, stride], dtype=np.float32), scales))
            nodes.append(
                helper.make_node(
                    "Resize",
                    [prev, "", scales],
                    [name],
                    mode="nearest",
                    coordinate_transformation_mode="asymmetric",
                    nearest_mode="floor",
                )
            )
            out_c = prev_c
            out_hw = (prev_hw[0] * stride, prev_hw[1] * stride)
        elif kind == "yolo":
            head = f"head_{prev_hw[0]}"
            nodes.append(helper.make_node("Identity", [prev], [head]))
            outputs.append(helper.make_tensor_value_info(head, TensorProto.FLOAT, [1, prev_c, prev_hw[0], prev_hw[1]]))
            heads += 1
            nodes.append(helper.make_node("Identity", [prev], [name]))
            out_c, out_hw = prev_c, prev_hw
        else:
            raise SystemExit(f"layer {i}: [{kind}] is not supported")
        names.append(name)
        chans.append(out_c)
        sizes.append(out_hw)
        prev, prev_c, prev_hw = name, out_c, out_hw

    if pos != weights.size:
        raise SystemExit(f"{weights_path}: {weights.size - pos} weights left over; cfg and weights do not match")
    graph = helper.make_graph(
        nodes,
        "yolov3_tiny",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, channels, height, width])],
        outputs,
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="mars-darknet2onnx")
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, out_path)
    print(f"{out_path}: {len(nodes)} nodes, {heads} heads, {pos} weights")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    main(*sys.argv[1:])
