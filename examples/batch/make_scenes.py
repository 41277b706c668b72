#!/usr/bin/env python3
"""Writes the small scenes of the batch example (run once; outputs are
checked in, a few KiB each): a sphere lamp over a crate (glTF), a crate (OBJ),
a panel light (glTF) and a pillar (OFF). Units: metres, +Y up."""
import base64, json, math, struct

def icosphere(level):
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    v = [tuple(c / math.sqrt(sum(x * x for x in p)) for c in p) for p in v]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
         (8, 6, 7), (9, 8, 1)]
    for _ in range(level):
        cache, nf = {}, []
        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                p = [(x + y) / 2 for x, y in zip(v[a], v[b])]
                n = math.sqrt(sum(c * c for c in p))
                v.append(tuple(c / n for c in p))
                cache[key] = len(v) - 1
            return cache[key]
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = nf
    return v, f

def box(sx, sy, sz, cy=0.0):
    hx, hy, hz = sx / 2, sy / 2, sz / 2
    v = [(x * hx, cy + y * hy, z * hz) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    # index = 4*(x>0) + 2*(y>0) + (z>0); outward counter-clockwise quads
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = []
    for a, b, c, d in quads:
        f += [(a, b, c), (a, c, d)]
    return v, f

def gltf(objects, medium, path):
    """objects: list of (name, vertices, faces, material dict, translation)."""
    blob, views, accessors, meshes, nodes, materials = b"", [], [], [], [], []
    for name, v, f, material, translation in objects:
        pos = b"".join(struct.pack("<3f", *p) for p in v)
        idx = b"".join(struct.pack("<I", i) for tri in f for i in tri)
        for data, target in ((pos, 34962), (idx, 34963)):
            views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data), "target": target})
            blob += data
        lo = [min(p[a] for p in v) for a in range(3)]
        hi = [max(p[a] for p in v) for a in range(3)]
        accessors.append({"bufferView": len(views) - 2, "componentType": 5126, "count": len(v), "type": "VEC3",
                          "min": lo, "max": hi})
        accessors.append({"bufferView": len(views) - 1, "componentType": 5125, "count": 3 * len(f), "type": "SCALAR"})
        materials.append(material)
        meshes.append({"name": name.lower(), "primitives": [{"attributes": {"POSITION": len(accessors) - 2},
                                                              "indices": len(accessors) - 1,
                                                              "material": len(materials) - 1}]})
        nodes.append({"name": name, "mesh": len(meshes) - 1, "translation": list(translation)})
    doc = {"asset": {"version": "2.0", "generator": "haze examples/batch/make_scenes.py"},
           "extensionsUsed": ["KHR_materials_emissive_strength"],
           "scene": 0,
           "scenes": [{"nodes": list(range(len(nodes))), "extras": {"haze": {"medium": medium}}}],
           "nodes": nodes, "meshes": meshes, "materials": materials, "accessors": accessors, "bufferViews": views,
           "buffers": [{"byteLength": len(blob),
                        "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}]}
    with open(path, "w") as out:
        json.dump(doc, out, indent=1)
        out.write("\n")

emitter = lambda strength: {"name": "emitter", "emissiveFactor": [1.0, 0.9, 0.8],
                            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": strength}}}
grey = {"name": "grey", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1], "metallicFactor": 0}}

sv, sf = icosphere(2)
sv = [tuple(0.15 * c for c in p) for p in sv]
bv, bf = box(0.6, 0.6, 0.6)
gltf([("Lamp", sv, sf, emitter(30.0), (0, 1.2, 0)), ("Crate", bv, bf, grey, (0, 0.3, 0))],
     {"sigma_t": 0.1, "sigma_s": 0.08, "g": 0.3}, "scenes/lamp.gltf")

pv = [(-0.4, 0, -0.25), (0.4, 0, -0.25), (0.4, 0, 0.25), (-0.4, 0, 0.25)]
pf = [(0, 1, 2), (0, 2, 3)]  # normal -Y: emits downward
gltf([("Panel", pv, pf, emitter(15.0), (0, 2.0, 0))], {"sigma_t": 0.05}, "scenes/panel.gltf")

with open("scenes/crate.obj", "w") as out:
    out.write("# a 1 m crate (haze examples/batch/make_scenes.py)\n")
    v, f = box(1, 1, 1, 0.5)
    for p in v:
        out.write("v %g %g %g\n" % p)
    for a, b, c in f:
        out.write("f %d %d %d\n" % (a + 1, b + 1, c + 1))

with open("scenes/pillar.off", "w") as out:
    v, f = box(0.3, 2.0, 0.3, 1.0)
    out.write("OFF\n%d %d 0\n" % (len(v), len(f)))
    for p in v:
        out.write("%g %g %g\n" % p)
    for a, b, c in f:
        out.write("3 %d %d %d\n" % (a, b, c))
