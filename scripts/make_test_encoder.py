#!/usr/bin/env python3
"""Writes a tiny ONNX image encoder for testing the CLIP-style model slot.

Usage: make_test_encoder.py OUT.onnx

It is not CLIP (no image-text model can be had offline): it averages each
colour channel of the normalised 1x3x224x224 input and projects the three
means to an 8-d embedding with a fixed matrix, so tests can check the slot's
preprocessing, inference and nearest-prototype room typing end to end.
"""

import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

W = np.array(
    [
        [1, 0, 0, 1, 0.5, 0, 0, 0.2],
        [0, 1, 0, 1, 0.5, 0, 0, 0.2],
        [0, 0, 1, 1, 0.5, 0, 0, 0.2],
    ],
    dtype=np.float32,
)
nodes = [
    helper.make_node("GlobalAveragePool", ["images"], ["pooled"]),
    helper.make_node("Flatten", ["pooled"], ["flat"], axis=1),
    helper.make_node("MatMul", ["flat", "W"], ["embedding"]),
]
graph = helper.make_graph(
    nodes,
    "tiny_encoder",
    [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 224, 224])],
    [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, [1, 8])],
    [numpy_helper.from_array(W, "W")],
)
model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="mars-test-encoder")
model.ir_version = 8
onnx.checker.check_model(model)
onnx.save(model, sys.argv[1])
