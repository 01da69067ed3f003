"""Names an ONNX graph's constants, tensors and nodes by their order in the
graph, so that two conversions of one model give the same bytes (tf2onnx
numbers its names in an order that varies from run to run).

    python scripts/onnx_canon.py IN.onnx OUT.onnx [--batch]

--batch makes a one-image graph take any number of images: the leading
dimension of its inputs, outputs and shapes becomes "N" and a Reshape to
[1, ...] becomes [-1, ...] (the classifier runs a photo's five crops at
once, 1.6 times faster than one by one).

--uint8 writes an int8-quantised graph's zero points and quantised weights
as uint8 (each value plus 128: the same numbers, so the same model). ONNX
Runtime then runs every convolution as a uint8 x uint8 QLinearConv. Left
int8, it runs most of them with uint8 activations and int8 weights, and on
x86 without VNNI that kernel adds pairs of products in 16 bits, which
saturate: the classifier's top class on 120 crops of household photos
differed from TensorFlow Lite's own interpreter on 26 of them (1 with
--uint8), and its uint8 graph runs in about two thirds of the time.
"""
import sys
import numpy as np
import onnx
from onnx import numpy_helper

args = [a for a in sys.argv[1:] if not a.startswith("--")]
batch = "--batch" in sys.argv[1:]
uint8 = "--uint8" in sys.argv[1:]
src, out = args
m = onnx.load(src)
g = m.graph
if uint8:
    by_name = {i.name: i for i in g.initializer}
    shifted = {}

    def as_uint8(name):
        if name not in shifted:
            v = numpy_helper.to_array(by_name[name]).astype(np.int16) + 128
            shifted[name] = numpy_helper.from_array(v.astype(np.uint8), name + "_u8")
        return shifted[name].name

    for node in g.node:
        if node.op_type not in ("QuantizeLinear", "DequantizeLinear") or len(node.input) < 3:
            continue
        zero = by_name.get(node.input[2])
        if zero is None or zero.data_type != onnx.TensorProto.INT8:
            continue
        if node.input[0] in by_name:
            node.input[0] = as_uint8(node.input[0])
        node.input[2] = as_uint8(node.input[2])
    used = {t for node in g.node for t in node.input}
    kept = [i for i in g.initializer if i.name in used] + list(shifted.values())
    del g.initializer[:]
    g.initializer.extend(kept)
    # The int8 tensors' recorded types no longer hold; ONNX Runtime infers them.
    del g.value_info[:]
if batch:
    shapes = {n.input[1] for n in g.node if n.op_type == "Reshape"}
    for init in g.initializer:
        if init.name in shapes:
            v = numpy_helper.to_array(init).copy()
            if v.ndim == 1 and len(v) > 0 and v[0] == 1:
                v[0] = -1
                init.CopyFrom(numpy_helper.from_array(v, init.name))
    for v in list(g.input) + list(g.output) + list(g.value_info):
        dims = v.type.tensor_type.shape.dim
        if len(dims) > 0 and dims[0].dim_value == 1:
            dims[0].dim_param = "N"
keep = {v.name for v in g.input} | {v.name for v in g.output}
inits = {i.name for i in g.initializer}
names = {}


def name_of(old, prefix):
    if old in keep or old == "":
        return old
    if old not in names:
        names[old] = f"{prefix}{len(names)}"
    return names[old]


for k, node in enumerate(g.node):
    for j, t in enumerate(node.input):
        node.input[j] = name_of(t, "c" if t in inits else "t")
    for j, t in enumerate(node.output):
        node.output[j] = name_of(t, "t")
    node.name = f"n{k}"
    node.ClearField("doc_string")
    if not node.domain:
        node.ClearField("domain")
for i in g.initializer:
    i.name = name_of(i.name, "c")
ordered = sorted(g.initializer, key=lambda i: int(i.name[1:]))
del g.initializer[:]
g.initializer.extend(ordered)
for v in g.value_info:
    v.name = name_of(v.name, "t")
g.ClearField("doc_string")
onnx.save(m, out)
