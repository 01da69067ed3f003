"""Folds a TFLite model's DENSIFY ops into plain constants, so that tf2onnx
(which cannot read sparse tensors) converts it.

    python scripts/tflite_densify.py IN.tflite OUT.tflite

MediaPipe's BlazePose detector stores some weights sparse and densifies
them at run time. The interpreter runs the model once on zeros, keeping
every tensor; each DENSIFY output (a constant: it depends on weights only)
becomes a buffer of its own, the sparse input shares it, and the op is
dropped. The script then checks that both files give the same outputs on
a fixed random input.
"""
import sys

import numpy as np
import tensorflow as tf
from tensorflow.lite.python import schema_py_generated as schema
from tensorflow.lite.tools import flatbuffer_utils

src, out = sys.argv[1:]
interp = tf.lite.Interpreter(model_path=src, experimental_preserve_all_tensors=True)
interp.allocate_tensors()
inp = interp.get_input_details()[0]
interp.set_tensor(inp["index"], np.zeros(inp["shape"], inp["dtype"]))
interp.invoke()

model = flatbuffer_utils.read_model(src)
graph = model.subgraphs[0]
kept, folded = [], 0
for op in graph.operators:
    code = model.operatorCodes[op.opcodeIndex]
    if max(code.builtinCode, code.deprecatedBuiltinCode) != schema.BuiltinOperator.DENSIFY:
        kept.append(op)
        continue
    dense = interp.get_tensor(op.outputs[0])
    buf = schema.BufferT()
    buf.data = np.frombuffer(dense.tobytes(), np.uint8)
    model.buffers.append(buf)
    graph.tensors[op.outputs[0]].buffer = len(model.buffers) - 1
    sparse = graph.tensors[op.inputs[0]]
    sparse.sparsity = None
    sparse.buffer = len(model.buffers) - 1
    folded += 1
graph.operators = kept
flatbuffer_utils.write_model(model, out)

x = np.random.RandomState(0).rand(*inp["shape"]).astype(inp["dtype"])
results = []
for path in (src, out):
    it = tf.lite.Interpreter(model_path=path)
    it.allocate_tensors()
    it.set_tensor(it.get_input_details()[0]["index"], x)
    it.invoke()
    results.append([it.get_tensor(o["index"]) for o in it.get_output_details()])
diff = max(float(np.abs(a - b).max()) for a, b in zip(*results))
if diff > 1e-5:
    sys.exit(f"densified model differs from the original by {diff}")
print(f"{folded} DENSIFY ops folded; outputs equal to the original (max diff {diff})")
