#!/usr/bin/env python3
"""Writes the oracle test's scenes (tests/oracle.rs) into this folder.

Each scene is a plan request whose interpolated motion drives an arm through
one or more obstacles; each obstacle is placed on that motion here, by the
skeleton's forward kinematics and the planner's spline (docs/contract.md
§2.1, §3 step 1, re-done in plain Python), at a chosen limb point and time,
with a small offset so the arm does not pass through its middle.

    python3 tests/data/oracle_scenes/generate.py          # (re)write the JSON files
    python3 tests/data/oracle_scenes/generate.py --check  # and plan each with target/debug/viapoint

`--check` prints, per scene, what the planner of the day answers (status,
corrections as arm:task:obstacle:θ, what is unresolved). Solvability is not
taken from the planner: tests/oracle.rs corrects every scene with the
oracle's own via postures (its `oracle_chain`) and asserts that one via
keyframe per collision clears it; the scenes were tuned until it did. The
files are deterministic: rerunning rewrites them byte for byte.
"""

import copy
import json
import math
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
SKELETON = json.load(open(os.path.join(ROOT, "data", "skeletons", "adult-50th.json")))

# ---------------------------------------------------------------------------
# Small vector and rotation helpers (3-vectors as lists, matrices as rows)
# ---------------------------------------------------------------------------


def add(a, b):
    return [a[i] + b[i] for i in range(3)]


def sub(a, b):
    return [a[i] - b[i] for i in range(3)]


def scale(a, s):
    return [x * s for x in a]


def dot(a, b):
    return sum(a[i] * b[i] for i in range(3))


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def norm(a):
    return math.sqrt(dot(a, a))


def unit(a):
    n = norm(a)
    return [x / n for x in a]


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def matvec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def axis_angle(axis, deg):
    """Rotation matrix about a unit axis (Rodrigues)."""
    x, y, z = unit(axis)
    t = math.radians(deg)
    c, s, C = math.cos(t), math.sin(t), 1 - math.cos(t)
    return [
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ]


def quat_axis_angle(axis, deg):
    """Quaternion [x, y, z, w] of a turn about an axis."""
    x, y, z = unit(axis)
    h = math.radians(deg) / 2
    s = math.sin(h)
    return [x * s, y * s, z * s, math.cos(h)]


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]


def quat_y_to(d):
    """The shortest turn taking local +Y onto direction d (a cylinder's or
    capsule's axis)."""
    d = unit(d)
    y = [0.0, 1.0, 0.0]
    c = dot(y, d)
    if c > 1 - 1e-12:
        return [0.0, 0.0, 0.0, 1.0]
    if c < -1 + 1e-12:
        return [1.0, 0.0, 0.0, 0.0]
    return quat_axis_angle(cross(y, d), math.degrees(math.acos(c)))


# ---------------------------------------------------------------------------
# Kinematics and spline (docs/contract.md §2.1 and §3 step 1)
# ---------------------------------------------------------------------------


def forward(sk, pose):
    """World (rotation, origin) of every joint at a pose {joint: [deg, ...]}."""
    joints = {j["name"]: j for j in sk["joints"]}
    out = {}

    def frame(name):
        if name in out:
            return out[name]
        j = joints[name]
        if j["parent"] is None:
            r, p = [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.0, 0.0, 0.0]
        else:
            r, p = frame(j["parent"])
        p = add(p, matvec(r, j["offset"]))
        angles = pose.get(name, [0.0] * len(j.get("dofs", [])))
        for dof, a in zip(j.get("dofs", []), angles):
            r = matmul(r, axis_angle(dof["axis"], a))
        out[name] = (r, p)
        return out[name]

    for j in sk["joints"]:
        frame(j["name"])
    return out


def limb_point(sk, pose, limb, frac):
    """The point `frac` of the way from a limb's start to its end, world."""
    l = next(x for x in sk["limbs"] if x["name"] == limb)
    r, p = forward(sk, pose)[l["joint"]]
    a = add(p, matvec(r, l["start"]))
    b = add(p, matvec(r, l["end"]))
    return add(a, scale(sub(b, a), frac)), unit(sub(b, a))


def dof_names(sk):
    return [(j["name"], k) for j in sk["joints"] for k in range(len(j.get("dofs", [])))]


def spline_pose(sk, keyframes, t):
    """The clamped C2 cubic spline of the keyframes at time t, as a pose."""
    names = dof_names(sk)
    times = [k["time"] for k in keyframes]
    ys = [[k["pose"].get(j, [0.0] * 3)[i] if j in k["pose"] else 0.0 for (j, i) in names] for k in keyframes]
    n = len(times)
    h = [times[i + 1] - times[i] for i in range(n - 1)]
    seg = max(i for i in range(n - 1) if times[i] <= t) if t < times[-1] else n - 2
    u = t - times[seg]
    pose = {}
    for d, (j, i) in enumerate(names):
        y = [ys[k][d] for k in range(n)]
        delta = [(y[k + 1] - y[k]) / h[k] for k in range(n - 1)]
        m = [0.0] * n
        if n > 2:
            # Tridiagonal C2 system for the interior slopes (Thomas algorithm).
            cp, dp = [0.0] * n, [0.0] * n
            for k in range(1, n - 1):
                a, b, c = h[k], 2 * (h[k - 1] + h[k]), h[k - 1]
                r = 3 * (h[k] * delta[k - 1] + h[k - 1] * delta[k])
                if k > 1:
                    b -= a * cp[k - 1]
                    r -= a * dp[k - 1]
                cp[k], dp[k] = c / b, r / b
            m[n - 2] = dp[n - 2]
            for k in range(n - 3, 0, -1):
                m[k] = dp[k] - cp[k] * m[k + 1]
        hs = h[seg]
        c2 = (3 * delta[seg] - 2 * m[seg] - m[seg + 1]) / hs
        c3 = (m[seg] + m[seg + 1] - 2 * delta[seg]) / (hs * hs)
        v = y[seg] + u * (m[seg] + u * (c2 + u * c3))
        pose.setdefault(j, [0.0] * len(next(x for x in sk["joints"] if x["name"] == j)["dofs"]))[i] = v
    return pose


# ---------------------------------------------------------------------------
# Scene building
# ---------------------------------------------------------------------------


def kf(t, **joints):
    return {"time": t, "pose": {j: list(v) for j, v in joints.items()}}


def r3(v):
    return [round(x, 4) for x in v]


def r7(q):
    return [round(x, 7) for x in q]


def place(sk, keys, limb, frac, t, offset=(0.0, 0.0, 0.0)):
    """Where limb point `frac` is at time t of the keyframes' motion, plus an
    offset; and the limb's direction there."""
    p, d = limb_point(sk, spline_pose(sk, keys, t), limb, frac)
    return r3(add(p, list(offset))), d


def obstacle(oid, shape, position, rotation=None):
    o = {"id": oid, "shape": shape, "position": position}
    if rotation is not None:
        o["rotation"] = r7(rotation)
    return o


def sphere(r):
    return {"type": "sphere", "radius": r}


def box(hx, hy, hz):
    return {"type": "box", "half_extents": [hx, hy, hz]}


def cylinder(r, hh):
    return {"type": "cylinder", "radius": r, "half_height": hh}


def capsule(r, hh):
    return {"type": "capsule", "radius": r, "half_height": hh}


def convex_octahedron(a, b, c):
    """A convex hull of eight points: an irregular octahedron with a few
    extra corner points (the hull drops none of them, it is just convex)."""
    return {
        "type": "convex",
        "points": [[a, 0, 0], [-a, 0, 0], [0, b, 0], [0, -b, 0], [0, 0, c], [0, 0, -c], [0.4 * a, 0.4 * b, 0.4 * c],
                   [-0.4 * a, -0.4 * b, 0.4 * c]],
    }


def mesh_box(hx, hy, hz):
    """A closed triangle mesh of a box, counter-clockwise seen from outside."""
    v = [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    # Vertex index = 4·(x>0) + 2·(y>0) + (z>0).
    quads = [
        (0, 1, 3, 2),  # -x
        (4, 6, 7, 5),  # +x
        (0, 4, 5, 1),  # -y
        (2, 3, 7, 6),  # +y
        (0, 2, 6, 4),  # -z
        (1, 5, 7, 3),  # +z
    ]
    tris = []
    for a, b, c, d in quads:
        tris += [[a, b, c], [a, c, d]]
    return {"type": "mesh", "vertices": v, "indices": tris}


def scaled_skeleton(name, factor, mass_factor):
    """The built-in figure with every length times `factor` and every mass
    times `mass_factor`: a second skeleton, sent inline (docs/contract.md
    §2.1), whose arms are not the built-in's."""
    sk = copy.deepcopy(SKELETON)
    sk["name"] = name
    sk.pop("note", None)
    for j in sk["joints"]:
        j.pop("note", None)
        j["offset"] = [round(x * factor, 6) for x in j["offset"]]
    for l in sk["limbs"]:
        l.pop("note", None)
        l["start"] = [round(x * factor, 6) for x in l["start"]]
        l["end"] = [round(x * factor, 6) for x in l["end"]]
        l["radius"] = round(l["radius"] * factor, 6)
        l["mass"] = round(l["mass"] * mass_factor, 6)
    return sk


def scene(sk_ref, keys, obstacles, options=None):
    s = {"skeleton": sk_ref, "keyframes": keys, "obstacles": obstacles}
    if options:
        s["options"] = options
    return s


SCENES = {}


def add_scene(name, covers, sk, sk_ref, keys, obstacles_fn, options=None):
    SCENES[name] = (covers, scene(sk_ref, keys, obstacles_fn(sk, keys), options))


D = SKELETON
# Motions (right arm; the left's angles mirror them through its mirrored axes).
FORWARD = [kf(0, r_shoulder=[0, 10, 0], r_elbow=[10, 0]), kf(1, r_shoulder=[100, 10, 0], r_elbow=[10, 0])]
LATERAL = [kf(0, r_shoulder=[0, 10, 0], r_elbow=[20, 0]), kf(1, r_shoulder=[0, 100, 0], r_elbow=[20, 0])]
DIAGONAL = [kf(0, r_shoulder=[20, 20, 0], r_elbow=[30, 0]), kf(1, r_shoulder=[60, -20, 40], r_elbow=[60, 0])]
BENT = [kf(0, r_shoulder=[10, 10, 0], r_elbow=[90, 0]), kf(1, r_shoulder=[80, 30, -20], r_elbow=[40, 0])]
# Elbow-task motions: the elbow flexed so the forearm points forward, the
# upper arm sweeping sideways or forwards.
ELBOW_LATERAL = [kf(0, r_shoulder=[0, 10, 0], r_elbow=[90, 0]), kf(1, r_shoulder=[0, 90, 0], r_elbow=[90, 0])]
ELBOW_FORWARD = [kf(0, r_shoulder=[0, 30, 0], r_elbow=[100, 0]), kf(1, r_shoulder=[90, 30, 0], r_elbow=[100, 0])]
THREE = [
    kf(0, r_shoulder=[0, 10, 0], r_elbow=[10, 0]),
    kf(0.5, r_shoulder=[60, 30, 0], r_elbow=[40, 0]),
    kf(1.2, r_shoulder=[100, 0, 30], r_elbow=[20, 0]),
]


def mirror(keys):
    """The same motion on the left arm (its axes mirror the right's)."""
    out = []
    for k in keys:
        pose = {}
        for j, v in k["pose"].items():
            pose["l_" + j[2:] if j.startswith("r_") else j] = list(v)
        out.append({"time": k["time"], "pose": pose})
    return out


# --- right arm, hand task ---------------------------------------------------

add_scene("r_hand_sphere_forward", "right arm, hand task, sphere, forward raise", D, "adult-50th", FORWARD,
          lambda sk, k: [obstacle("Ball", sphere(0.05), place(sk, k, "r_hand", 0.6, 0.5, (0.02, 0.0, 0.0))[0])])

add_scene("r_hand_box_forward", "right arm, hand task, axis-aligned box, forward raise", D, "adult-50th", FORWARD,
          lambda sk, k: [obstacle("Box", box(0.05, 0.04, 0.04), place(sk, k, "r_hand", 0.5, 0.45, (0.03, 0, 0))[0])])

add_scene("r_hand_box_oblique", "right arm, hand task, rotated box, diagonal reach", D, "adult-50th", DIAGONAL,
          lambda sk, k: [obstacle("Crate", box(0.04, 0.12, 0.03), place(sk, k, "r_forearm", 0.8, 0.5)[0],
                                  quat_mul(quat_axis_angle([1, 0, 0], 30), quat_axis_angle([0, 1, 0], 25)))])

add_scene("r_hand_cylinder_oblique", "right arm, hand task, cylinder tilted 45°, diagonal reach", D, "adult-50th",
          DIAGONAL,
          lambda sk, k: [obstacle("Pole", cylinder(0.035, 0.25), place(sk, k, "r_forearm", 0.6, 0.5)[0],
                                  quat_axis_angle([0, 0, 1], 45))])

add_scene("r_hand_capsule_lateral", "right arm, hand task, oblique capsule, lateral raise", D, "adult-50th", LATERAL,
          lambda sk, k: [obstacle("Rod", capsule(0.03, 0.15), place(sk, k, "r_hand", 0.5, 0.5, (0, 0, 0.02))[0],
                                  quat_y_to([0.3, 0.2, 1.0]))])

add_scene("r_hand_capsule_bent", "right arm, hand task, capsule, bent-elbow reach", D, "adult-50th", BENT,
          lambda sk, k: [obstacle("Bar", capsule(0.025, 0.2), place(sk, k, "r_hand", 0.5, 0.5)[0],
                                  quat_y_to([1.0, 0.1, 0.2]))])

add_scene("r_hand_convex", "right arm, hand task, convex hull, forward raise", D, "adult-50th", FORWARD,
          lambda sk, k: [obstacle("Hull", convex_octahedron(0.06, 0.05, 0.05),
                                  place(sk, k, "r_hand", 0.6, 0.5, (0.01, 0, 0))[0], quat_axis_angle([0, 1, 1], 20))])

add_scene("r_hand_mesh", "right arm, hand task, closed triangle mesh (a box), lateral raise", D, "adult-50th",
          LATERAL,
          lambda sk, k: [obstacle("Mesh", mesh_box(0.04, 0.04, 0.05), place(sk, k, "r_hand", 0.5, 0.5)[0],
                                  quat_axis_angle([1, 0, 0], 15))])

add_scene("r_hand_three_keys", "right arm, hand task, three keyframes, sphere on the second segment", D,
          "adult-50th", THREE,
          lambda sk, k: [obstacle("Ball", sphere(0.045), place(sk, k, "r_hand", 0.5, 0.85)[0])])

add_scene("r_hand_three_keys_box", "right arm, hand task, three keyframes, rotated box on the first segment", D,
          "adult-50th", THREE,
          lambda sk, k: [obstacle("Box", box(0.03, 0.03, 0.08), place(sk, k, "r_forearm", 0.9, 0.25)[0],
                                  quat_axis_angle([0, 1, 0], 35))])

add_scene("r_hand_two_obstacles", "right arm, two obstacles (sphere, cylinder) on one reach", D, "adult-50th",
          FORWARD,
          lambda sk, k: [
              obstacle("Low", sphere(0.04), place(sk, k, "r_hand", 0.5, 0.3)[0]),
              obstacle("High", cylinder(0.03, 0.1), place(sk, k, "r_hand", 0.5, 0.75)[0],
                       quat_axis_angle([0, 0, 1], 90)),
          ])

add_scene("r_hand_frames_40", "right arm, hand task, cylinder, 40 frames", D, "adult-50th", DIAGONAL,
          lambda sk, k: [obstacle("Cy", cylinder(0.04, 0.3), place(sk, k, "r_forearm", 0.7, 0.5, (0.02, 0, 0))[0])],
          {"frames": 40})

add_scene("r_hand_frames_8", "right arm, hand task, sphere, 8 frames", D, "adult-50th", FORWARD,
          lambda sk, k: [obstacle("Ball", sphere(0.06), place(sk, k, "r_hand", 0.4, 0.5)[0])], {"frames": 8})

add_scene("r_hand_limit_20", "right arm, hand task, divergence limit 20°", D, "adult-50th", DIAGONAL,
          lambda sk, k: [obstacle("Cy", cylinder(0.04, 0.5), place(sk, k, "r_forearm", 0.7, 0.5)[0])],
          {"divergence_limit_deg": 20})

add_scene("r_hand_limit_1", "right arm, hand task, a tight divergence limit (1°)", D, "adult-50th",
          FORWARD,
          lambda sk, k: [obstacle("Box", box(0.04, 0.04, 0.04), place(sk, k, "r_hand", 0.5, 0.5)[0],
                                  quat_axis_angle([1, 1, 0], 30))],
          {"divergence_limit_deg": 1})

# At 2 cm of clearance the left arm hanging at rest would touch the thigh:
# here it hangs a little abducted.
LATERAL_APART = [dict(k, pose=dict(k["pose"], l_shoulder=[0, 15, 0])) for k in LATERAL]
add_scene("r_hand_clearance", "right arm, hand task, clearance 2 cm and proximity 15 cm", D, "adult-50th",
          LATERAL_APART,
          lambda sk, k: [obstacle("Ball", sphere(0.05), place(sk, k, "r_forearm", 0.8, 0.5)[0])],
          {"clearance": 0.02, "proximity": 0.15})

# --- right arm, elbow task --------------------------------------------------

add_scene("r_elbow_sphere", "right arm, elbow task, sphere, lateral raise", D, "adult-50th", ELBOW_LATERAL,
          lambda sk, k: [obstacle("Ball", sphere(0.04), place(sk, k, "r_upper_arm", 0.7, 0.5, (0, 0, -0.02))[0])])

add_scene("r_elbow_box_oblique", "right arm, elbow task, rotated box, lateral raise", D, "adult-50th",
          ELBOW_LATERAL,
          lambda sk, k: [obstacle("Box", box(0.03, 0.03, 0.06), place(sk, k, "r_upper_arm", 0.75, 0.5)[0],
                                  quat_mul(quat_axis_angle([0, 0, 1], 30), quat_axis_angle([1, 0, 0], 20)))])

add_scene("r_elbow_cylinder", "right arm, elbow task, cylinder, forward raise", D, "adult-50th", ELBOW_FORWARD,
          lambda sk, k: [obstacle("Cx", cylinder(0.03, 0.12), place(sk, k, "r_upper_arm", 0.7, 0.5)[0],
                                  quat_axis_angle([0, 0, 1], 90))])

add_scene("r_elbow_capsule_oblique", "right arm, elbow task, oblique capsule, forward raise", D, "adult-50th",
          ELBOW_FORWARD,
          lambda sk, k: [obstacle("Rod", capsule(0.025, 0.1), place(sk, k, "r_upper_arm", 0.65, 0.5)[0],
                                  quat_y_to([1.0, 0.4, -0.3]))])

add_scene("r_elbow_limit_10", "right arm, elbow task, divergence limit 10° below the optimum (so none meets it)",
          D, "adult-50th", ELBOW_LATERAL,
          lambda sk, k: [obstacle("Ball", sphere(0.045), place(sk, k, "r_upper_arm", 0.6, 0.5, (0, 0.02, -0.02))[0])],
          {"divergence_limit_deg": 10})

# --- left arm ---------------------------------------------------------------

add_scene("l_hand_sphere_lateral", "left arm, hand task, sphere, lateral raise", D, "adult-50th", mirror(LATERAL),
          lambda sk, k: [obstacle("Ball", sphere(0.05), place(sk, k, "l_hand", 0.6, 0.5, (0, 0, -0.015))[0])])

add_scene("l_hand_box_oblique", "left arm, hand task, rotated box, forward raise", D, "adult-50th", mirror(FORWARD),
          lambda sk, k: [obstacle("Box", box(0.06, 0.03, 0.04), place(sk, k, "l_hand", 0.5, 0.5)[0],
                                  quat_mul(quat_axis_angle([0, 1, 0], -40), quat_axis_angle([1, 0, 0], 15)))])

add_scene("l_hand_cylinder_oblique", "left arm, hand task, cylinder tilted 30° the other way, diagonal reach", D,
          "adult-50th", mirror(DIAGONAL),
          lambda sk, k: [obstacle("Pole", cylinder(0.035, 0.3), place(sk, k, "l_forearm", 0.6, 0.5)[0],
                                  quat_axis_angle([1, 0, 1], 30))])

add_scene("l_hand_capsule", "left arm, hand task, upright capsule, bent-elbow reach", D, "adult-50th", mirror(BENT),
          lambda sk, k: [obstacle("Post", capsule(0.03, 0.12), place(sk, k, "l_hand", 0.5, 0.5, (0, 0, 0.02))[0])])

add_scene("l_hand_convex", "left arm, hand task, rotated convex hull, lateral raise", D, "adult-50th",
          mirror(LATERAL),
          lambda sk, k: [obstacle("Hull", convex_octahedron(0.05, 0.06, 0.04), place(sk, k, "l_hand", 0.5, 0.5)[0],
                                  quat_axis_angle([1, 0, 0], 40))])

add_scene("l_hand_mesh", "left arm, hand task, closed triangle mesh (a box), forward raise", D, "adult-50th",
          mirror(FORWARD),
          lambda sk, k: [obstacle("Mesh", mesh_box(0.05, 0.03, 0.04), place(sk, k, "l_hand", 0.6, 0.55)[0],
                                  quat_axis_angle([0, 0, 1], 20))])

add_scene("l_hand_three_keys", "left arm, hand task, three keyframes, capsule on the second segment", D,
          "adult-50th", mirror(THREE),
          lambda sk, k: [obstacle("Rod", capsule(0.025, 0.08), place(sk, k, "l_hand", 0.5, 0.85)[0],
                                  quat_axis_angle([0, 0, 1], 60))])

add_scene("l_hand_two_obstacles", "left arm, two obstacles (box, capsule) on one raise", D, "adult-50th",
          mirror(LATERAL),
          lambda sk, k: [
              obstacle("Near", box(0.03, 0.03, 0.03), place(sk, k, "l_hand", 0.5, 0.3)[0]),
              obstacle("Far", capsule(0.03, 0.08), place(sk, k, "l_hand", 0.5, 0.75)[0], quat_axis_angle([0, 0, 1], 90)),
          ])

add_scene("l_hand_frames_30_limit_10", "left arm, hand task, 30 frames and divergence limit 10°", D, "adult-50th",
          mirror(DIAGONAL),
          lambda sk, k: [obstacle("Cy", cylinder(0.04, 0.5), place(sk, k, "l_forearm", 0.7, 0.5)[0])],
          {"frames": 30, "divergence_limit_deg": 10})

add_scene("l_elbow_sphere", "left arm, elbow task, sphere, lateral raise", D, "adult-50th", mirror(ELBOW_LATERAL),
          lambda sk, k: [obstacle("Ball", sphere(0.04), place(sk, k, "l_upper_arm", 0.7, 0.5, (0, 0, 0.015))[0])])

add_scene("l_elbow_box", "left arm, elbow task, box, forward raise", D, "adult-50th", mirror(ELBOW_FORWARD),
          lambda sk, k: [obstacle("Box", box(0.04, 0.03, 0.03), place(sk, k, "l_upper_arm", 0.7, 0.5)[0])])

add_scene("l_elbow_capsule_oblique", "left arm, elbow task, oblique capsule, lateral raise", D, "adult-50th",
          mirror(ELBOW_LATERAL),
          lambda sk, k: [obstacle("Rod", capsule(0.02, 0.1), place(sk, k, "l_upper_arm", 0.75, 0.5)[0],
                                  quat_y_to([0.2, -0.5, 1.0]))])

add_scene("l_elbow_cylinder_oblique", "left arm, elbow task, oblique cylinder, forward raise", D, "adult-50th",
          mirror(ELBOW_FORWARD),
          lambda sk, k: [obstacle("Pipe", cylinder(0.025, 0.12), place(sk, k, "l_upper_arm", 0.7, 0.5)[0],
                                  quat_y_to([1.0, 0.0, 0.5]))])

# --- both arms, other skeleton ---------------------------------------------

BOTH = [
    kf(0, r_shoulder=[0, 10, 0], r_elbow=[10, 0], l_shoulder=[0, 10, 0], l_elbow=[20, 0]),
    kf(1, r_shoulder=[100, 10, 0], r_elbow=[10, 0], l_shoulder=[0, 100, 0], l_elbow=[20, 0]),
]
add_scene("both_arms", "both arms at once: a sphere on the right's reach, a box on the left's raise", D,
          "adult-50th", BOTH,
          lambda sk, k: [
              obstacle("Right", sphere(0.05), place(sk, k, "r_hand", 0.5, 0.5)[0]),
              obstacle("Left", box(0.04, 0.04, 0.04), place(sk, k, "l_hand", 0.5, 0.5)[0], quat_axis_angle([0, 1, 0], 30)),
          ])

SMALL = scaled_skeleton("small-figure", 0.8, 0.55)
add_scene("small_r_hand_cylinder", "another skeleton (inline, 0.8 × the built-in), right arm, hand task", SMALL,
          SMALL, DIAGONAL,
          lambda sk, k: [obstacle("Cy", cylinder(0.035, 0.4), place(sk, k, "r_forearm", 0.7, 0.5)[0])])

add_scene("small_l_elbow_sphere", "another skeleton (inline, 0.8 × the built-in), left arm, elbow task", SMALL,
          SMALL, mirror(ELBOW_LATERAL),
          lambda sk, k: [obstacle("Ball", sphere(0.035), place(sk, k, "l_upper_arm", 0.7, 0.5)[0])])


def main():
    for old in os.listdir(HERE):
        if old.endswith(".json"):
            os.remove(os.path.join(HERE, old))
    for name, (_, s) in sorted(SCENES.items()):
        with open(os.path.join(HERE, name + ".json"), "w") as f:
            json.dump(s, f, indent=1, ensure_ascii=False)
            f.write("\n")
    print(f"wrote {len(SCENES)} scenes")
    if "--check" in sys.argv:
        exe = os.path.join(ROOT, "target", "debug", "viapoint")
        for name, (covers, _) in sorted(SCENES.items()):
            out = subprocess.run([exe, "plan", os.path.join(HERE, name + ".json")], capture_output=True, text=True)
            if out.returncode != 0:
                print(f"{name:30} ERROR {out.stderr.strip()[:200]}")
                continue
            a = json.loads(out.stdout)
            corr = [f"{c['arm'][0]}:{c['task']}:{c['obstacle']}:{c['divergence_deg']:.1f}" for c in a["corrections"]]
            unres = [f"{u['obstacle']}:{u['reason']}" for u in a["unresolved"]]
            print(f"{name:30} {a['status']:15} {' '.join(corr):50} {' '.join(unres)}")


if __name__ == "__main__":
    main()
