#!/usr/bin/env python3
"""Writes scene.gltf: an area light above a table on a floor (the paper's
figure 4), a camera, and the fog medium in scene.extras.haze.medium.
Run once; the output is checked in (a few KiB). Units: metres, +Y up."""
import base64, json, math, struct, sys

positions, indices, primitives = [], [], []

def add_box(cx, cy, cz, sx, sy, sz):
    """Closed box, outward counter-clockwise faces; returns (first index, count)."""
    start_index = len(indices)
    hx, hy, hz = sx / 2, sy / 2, sz / 2
    faces = [  # (normal axis, sign): four corners counter-clockwise seen from outside
        [(-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)],     # +Z
        [(1, -1, -1), (-1, -1, -1), (-1, 1, -1), (1, 1, -1)], # -Z
        [(1, -1, 1), (1, -1, -1), (1, 1, -1), (1, 1, 1)],     # +X
        [(-1, -1, -1), (-1, -1, 1), (-1, 1, 1), (-1, 1, -1)], # -X
        [(-1, 1, 1), (1, 1, 1), (1, 1, -1), (-1, 1, -1)],     # +Y
        [(-1, -1, -1), (1, -1, -1), (1, -1, 1), (-1, -1, 1)], # -Y
    ]
    for quad in faces:
        base = len(positions)
        for (x, y, z) in quad:
            positions.append((cx + x * hx, cy + y * hy, cz + z * hz))
        indices.extend([base, base + 1, base + 2, base, base + 2, base + 3])
    return start_index, len(indices) - start_index

def add_quad(corners):
    start_index = len(indices)
    base = len(positions)
    positions.extend(corners)
    indices.extend([base, base + 1, base + 2, base, base + 2, base + 3])
    return start_index, len(indices) - start_index

# Floor: 8 m × 8 m at y = 0, facing +Y.
floor = add_quad([(-4, 0, 4), (4, 0, 4), (4, 0, -4), (-4, 0, -4)])
# Table: a top of 1.2 × 0.05 × 0.8 m at 0.75 m and four legs.
table_parts = [add_box(0, 0.75, 0, 1.2, 0.05, 0.8)]
for x in (-0.55, 0.55):
    for z in (-0.35, 0.35):
        table_parts.append(add_box(x, 0.3625, z, 0.05, 0.725, 0.05))
table = (table_parts[0][0], sum(c for _, c in table_parts))
# Area light: 0.6 m × 0.6 m at y = 2, emitting downward (one-sided).
light = add_quad([(-0.3, 2, -0.3), (0.3, 2, -0.3), (0.3, 2, 0.3), (-0.3, 2, 0.3)])

pos_bytes = b"".join(struct.pack("<3f", *p) for p in positions)
idx_bytes = b"".join(struct.pack("<I", i) for i in indices)
buffer = pos_bytes + idx_bytes
lo = [min(p[a] for p in positions) for a in range(3)]
hi = [max(p[a] for p in positions) for a in range(3)]

accessors = [{"bufferView": 0, "componentType": 5126, "count": len(positions), "type": "VEC3", "min": lo, "max": hi}]
def index_accessor(first, count):
    accessors.append({"bufferView": 1, "byteOffset": first * 4, "componentType": 5125, "count": count, "type": "SCALAR"})
    return len(accessors) - 1

def look_at_quaternion(eye, target):
    """Rotation taking the camera's -Z to (target - eye), +Y up."""
    f = [t - e for t, e in zip(target, eye)]
    n = math.sqrt(sum(c * c for c in f)); f = [c / n for c in f]
    up = (0, 1, 0)
    r = [f[1] * up[2] - f[2] * up[1], f[2] * up[0] - f[0] * up[2], f[0] * up[1] - f[1] * up[0]]
    n = math.sqrt(sum(c * c for c in r)); r = [c / n for c in r]
    u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]]
    z = [-c for c in f]
    m = [[r[0], u[0], z[0]], [r[1], u[1], z[1]], [r[2], u[2], z[2]]]  # columns: x, y, z axes
    w = math.sqrt(max(0.0, 1 + m[0][0] + m[1][1] + m[2][2])) / 2
    x = (m[2][1] - m[1][2]) / (4 * w)
    y = (m[0][2] - m[2][0]) / (4 * w)
    zq = (m[1][0] - m[0][1]) / (4 * w)
    return [x, y, zq, w]

eye, target = (0.0, 1.3, 3.6), (0.0, 0.9, 0.0)
gltf = {
    "asset": {"version": "2.0", "generator": "haze examples/table/make_scene.py"},
    "extensionsUsed": ["KHR_materials_emissive_strength"],
    "scene": 0,
    "scenes": [{"name": "table", "nodes": [0, 1, 2, 3],
                "extras": {"haze": {"medium": {"sigma_t": 0.1, "sigma_s": 0.08, "g": 0.3}}}}],
    "nodes": [
        {"name": "Floor", "mesh": 0},
        {"name": "Table", "mesh": 1},
        {"name": "AreaLight", "mesh": 2},
        {"name": "Camera", "camera": 0, "translation": list(eye), "rotation": look_at_quaternion(eye, target)},
    ],
    "meshes": [
        {"name": "floor", "primitives": [{"attributes": {"POSITION": 0}, "indices": index_accessor(*floor), "material": 0}]},
        {"name": "table", "primitives": [{"attributes": {"POSITION": 0}, "indices": index_accessor(*table), "material": 1}]},
        {"name": "light", "primitives": [{"attributes": {"POSITION": 0}, "indices": index_accessor(*light), "material": 2}]},
    ],
    "materials": [
        {"name": "floor", "pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.6, 0.6, 1], "metallicFactor": 0}},
        {"name": "wood", "pbrMetallicRoughness": {"baseColorFactor": [0.55, 0.35, 0.2, 1], "metallicFactor": 0}},
        {"name": "emitter", "emissiveFactor": [1.0, 0.95, 0.85],
         "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 20.0}}},
    ],
    "cameras": [{"type": "perspective", "perspective": {"yfov": 0.75, "znear": 0.05, "aspectRatio": 1.0}}],
    "buffers": [{"byteLength": len(buffer),
                 "uri": "data:application/octet-stream;base64," + base64.b64encode(buffer).decode()}],
    "bufferViews": [
        {"buffer": 0, "byteOffset": 0, "byteLength": len(pos_bytes), "target": 34962},
        {"buffer": 0, "byteOffset": len(pos_bytes), "byteLength": len(idx_bytes), "target": 34963},
    ],
    "accessors": accessors,
}
out = sys.argv[1] if len(sys.argv) > 1 else "scene.gltf"
with open(out, "w") as f:
    json.dump(gltf, f, indent=1)
    f.write("\n")
