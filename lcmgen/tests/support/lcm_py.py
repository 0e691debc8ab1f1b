"""Test helper: drives the Python classes that /usr/bin/lcm-gen -p (1.3.1) generated.

usage: python3 lcm_py.py PYDIR < requests
Each stdin line is a JSON request, each answered by one stdout line:
  {"op": "fp", "type": "pkg.t"}                 -> 16 hex digits of _get_packed_fingerprint()
  {"op": "encode", "type": "pkg.t", "value": V} -> hex of .encode()
V is a JSON object whose "__type" names the struct type; members hold ints, floats, bools,
strings, nested such objects, or lists of these.

lcm-gen 1.3.1's Python refers to a package-less type `t` through `import t` as the module,
not the class; the helper makes `import t` yield the class so such references work.
"""
import importlib
import json
import os
import sys

pydir = sys.argv[1]
sys.path.insert(0, pydir)

# package-less types: top-level t.py files (not packages)
toplevel = sorted(f[:-3] for f in os.listdir(pydir)
                  if f.endswith(".py") and os.path.isfile(os.path.join(pydir, f)))
mods = {n: importlib.import_module(n) for n in toplevel}
for m in list(sys.modules.values()) + list(mods.values()):
    d = getattr(m, "__dict__", None)
    if not isinstance(d, dict):
        continue
    for n in toplevel:
        if d.get(n) is mods[n]:
            setattr(m, n, getattr(mods[n], n))
for n, m in mods.items():
    sys.modules[n] = getattr(m, n)


def cls_of(name):
    if "." in name:
        pkg, short = name.rsplit(".", 1)
        return getattr(importlib.import_module(pkg), short)
    return sys.modules[name]


def build(v):
    if isinstance(v, dict):
        obj = cls_of(v["__type"])()
        for k, x in v.items():
            if k != "__type":
                setattr(obj, k, build(x))
        return obj
    if isinstance(v, list):
        return [build(x) for x in v]
    return v


out = []
for line in sys.stdin:
    line = line.strip()
    if not line:
        continue
    req = json.loads(line)
    c = cls_of(req["type"])
    if req["op"] == "fp":
        out.append(c._get_packed_fingerprint().hex())
    else:
        out.append(build(req["value"]).encode().hex())
sys.stdout.write("\n".join(out) + ("\n" if out else ""))
