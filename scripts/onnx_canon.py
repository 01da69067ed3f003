"""Names an ONNX graph's constants, tensors and nodes by their order in the
graph, so that two conversions of one model give the same bytes (tf2onnx
numbers its names in an order that varies from run to run).

    python scripts/onnx_canon.py IN.onnx OUT.onnx [--batch]

--batch makes a one-image graph take any number of images: the leading
dimension of its inputs, outputs and shapes becomes "N" and a Reshape to
[1, ...] becomes [-1, ...] (the classifier runs a photo's five crops at
once, 1.6 times faster than one by one).
"""
import sys
import onnx
from onnx import numpy_helper

args = [a for a in sys.argv[1:] if not a.startswith("--")]
batch = "--batch" in sys.argv[1:]
src, out = args
m = onnx.load(src)
g = m.graph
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
