"""Names an ONNX graph's constants, tensors and nodes by their order in the
graph, so that two conversions of one model give the same bytes (tf2onnx
numbers its names in an order that varies from run to run).

    python scripts/onnx_canon.py IN.onnx OUT.onnx
"""
import sys
import onnx

src, out = sys.argv[1:]
m = onnx.load(src)
g = m.graph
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
