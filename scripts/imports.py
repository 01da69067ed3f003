#!/usr/bin/env python3
"""The file-level import graph of each crate, from its `crate::` and
`super::` paths: the cycles (groups of files that import each other, one way
or another), and with --layers, the imports that run from a lower layer to a
higher one.

    scripts/imports.py                      every crate of the workspace
    scripts/imports.py core storage         only these crates' folders
    scripts/imports.py core --layers core/layers.txt
    scripts/imports.py --check ...          exit 1 on any cycle or upward import

A layers file names one layer a line, lowest first: module paths relative to
the crate's root, separated by spaces (`units geometry perception::camera`);
a module stands for itself and everything under it, and the longest name
that matches a file decides its layer (a file that imports nothing, such
as a folder's list of its modules, may stay out of every layer). Test
modules (`#[cfg(test)]`, any other attributes, `mod`, to the end of a
file) are left out: what a test imports is no design edge.
"""
import argparse
import os
import re
import sys
import tomllib

USE = re.compile(r"\buse\s+((?:crate|super|self)\b[^;]*);", re.S)
PATH = re.compile(r"\b(crate|super)((?:::[A-Za-z_][A-Za-z0-9_]*)+)")
TESTS = re.compile(
    r"^\s*#\[cfg\(test\)\]\s*\n(\s*#\[[^\n]*\]\s*\n)*\s*(pub(\([a-z]+\))?\s+)?mod\s+\w+\s*\{", re.M
)


def modules(src):
    """Module path (tuple) -> file, for every .rs file under src."""
    found = {}
    for dirpath, _, files in os.walk(src):
        for f in files:
            if not f.endswith(".rs"):
                continue
            rel = os.path.relpath(os.path.join(dirpath, f), src)
            parts = rel[:-3].split(os.sep)
            if parts[-1] in ("mod", "lib", "main"):
                parts = parts[:-1]
            found[tuple(parts)] = os.path.join(dirpath, f)
    return found


def strip_comments(text):
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r"//[^\n]*", "", text)


def expand(tree):
    """`a::{b, c::{d, e}}` -> [a::b, a::c::d, a::c::e] (as lists of names)."""
    tree = re.sub(r"\s+", "", tree)
    out = []

    def walk(prefix, s):
        i = s.find("{")
        if i < 0:
            out.append(prefix + [p for p in s.split("::") if p])
            return
        head = [p for p in s[:i].split("::") if p]
        body = s[i + 1 : s.rfind("}")]
        depth, start = 0, 0
        for j, ch in enumerate(body + ","):
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
            elif ch == "," and depth == 0:
                part = body[start:j]
                if part:
                    walk(prefix + head, part)
                start = j + 1

    walk([], tree)
    return [[p.split(" as ")[0] for p in path] for path in out]


def resolve(path, here, mods):
    """The module (tuple) that a path starting at crate/super names, or None."""
    if not path:
        return None
    if path[0] == "crate":
        base, rest = (), path[1:]
    elif path[0] in ("super", "self"):
        base = here
        rest = path
        while rest and rest[0] in ("super", "self"):
            if rest[0] == "super":
                base = base[:-1]
            rest = rest[1:]
    else:
        return None
    names = list(base) + [p for p in rest if p not in ("self", "*")]
    for n in range(len(names), -1, -1):
        if tuple(names[:n]) in mods:
            return tuple(names[:n])
    return None


def edges(src):
    mods = modules(src)
    graph = {m: set() for m in mods}
    for m, f in mods.items():
        text = strip_comments(open(f, encoding="utf-8").read())
        t = TESTS.search(text)
        if t:
            text = text[: t.start()]
        paths = []
        for u in USE.finditer(text):
            paths += expand(u.group(1))
        rest = USE.sub("", text)
        for p in PATH.finditer(rest):
            paths.append([p.group(1)] + [x for x in p.group(2).split("::") if x])
        for p in paths:
            # `super` in a/b.rs and in a/b/mod.rs alike is a.
            target = resolve(p, m, mods)
            if target is not None and target != m and target != ():
                graph[m].add(target)
    return mods, graph


def cycles(graph):
    """Strongly connected components with more than one file (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def layer_of(m, layers):
    best, depth = None, -1
    for i, names in enumerate(layers):
        for n in names:
            if m[: len(n)] == n and len(n) > depth:
                best, depth = i, len(n)
    return best


def name(m):
    return "::".join(m) if m else "(root)"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("crates", nargs="*", help="crate folders (default: every workspace member with src/)")
    ap.add_argument("--layers", help="a layers file (lowest layer first)")
    ap.add_argument("--check", action="store_true", help="exit 1 on a cycle or an upward import")
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, "Cargo.toml"), "rb") as f:
        members = tomllib.load(f)["workspace"]["members"]
    crates = a.crates or sorted(d for d in members if os.path.isdir(os.path.join(root, d, "src")))
    bad = 0
    for c in crates:
        src = os.path.join(root, c, "src")
        mods, graph = edges(src)
        found = cycles(graph)
        in_cycles = sum(len(x) for x in found)
        print(f"{c}: {len(mods)} files, {sum(len(v) for v in graph.values())} imports between files, "
              f"{len(found)} cycle(s) over {in_cycles} files")
        for comp in found:
            print("  cycle: " + " ".join(name(m) for m in comp))
        bad += len(found)
        if a.layers:
            layers = [tuple(tuple(n.split("::")) for n in line.split())
                      for line in open(a.layers, encoding="utf-8")
                      if line.strip() and not line.lstrip().startswith("#")]
            up = []
            for m, targets in sorted(graph.items()):
                lm = layer_of(m, layers)
                for t in sorted(targets):
                    lt = layer_of(t, layers)
                    if lm is not None and lt is not None and lt > lm:
                        up.append((m, t, lm, lt))
            unplaced = sorted(name(m) for m in mods if m and graph[m] and layer_of(m, layers) is None)
            print(f"  {len(up)} upward import(s) across {len(layers)} layers")
            for m, t, lm, lt in up:
                print(f"    {name(m)} (layer {lm}) -> {name(t)} (layer {lt})")
            if unplaced:
                print("  in no layer: " + " ".join(unplaced))
            bad += len(up) + len(unplaced)
    if a.check and bad:
        sys.exit(1)


if __name__ == "__main__":
    main()
