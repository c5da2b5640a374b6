#!/usr/bin/env python3
"""Draw the via posture of each correction of a plan as SVG, in the paper's
two views (Nebel, Eurographics 2000, figures of sections 5.1-5.3).

Usage:
    python3 docs/figures/render.py PLAN.json REQUEST.json OUT_PREFIX
    python3 docs/figures/render.py --selftest

PLAN.json is the answer of `viapoint plan REQUEST.json`; REQUEST.json is the
request it answers (its skeleton, keyframes and obstacles). Writes

    OUT_PREFIX-frontal.svg   the frontal plane X-Y, seen from the front (+Z):
                             the figure's right (-X) on the viewer's left
    OUT_PREFIX-sagittal.svg  the sagittal plane Y-Z, seen from the figure's
                             right side (-X): +Z (forwards) to the right

with one panel per correction, side by side, and prints one line per
correction to stdout: the via posture's elbow flexion, the upper arm's angle
to the vertical in the sagittal plane (shoulder->elbow projected on Y-Z,
measured from -Y, positive forwards) and the angle between the upper arm and
the plane containing the obstacle's axis and the shoulder.

Standard library only. World frame as in docs/contract.md: metres, +Y up, the
figure faces +Z, +X is the figure's left. Forward kinematics as in
docs/contract.md section 2.1: a joint's world transform is
T_parent * Translate(offset) * Rot(axis1, q1) * Rot(axis2, q2) * Rot(axis3, q3).
"""

import json
import math
import os
import sys

SCALE = 400.0  # pixels per metre, the same in every panel and both views
MARGIN = 0.06  # metres of empty border around the drawing in a panel
CAPTION_LINE_PX = 19  # caption line spacing under each panel
TITLE_PX = 24  # height of the title line over each panel
MIN_PANEL_PX = 600  # panels are at least this wide so that captions fit
FONT = "DejaVu Sans, Helvetica, Arial, sans-serif"

BODY_FILL = "#c8c8c8"
ARM_COLOUR = "#c0392b"
ARM_AXIS = "#5b1a13"
START_COLOUR = "#2e86c1"
END_COLOUR = "#27ae60"
OBSTACLE_FILL = "#f5b041"
OBSTACLE_STROKE = "#9c640c"

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


# ---------------------------------------------------------------- 3-vectors


def add(a, b):
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def mul(a, s):
    return [a[0] * s, a[1] * s, a[2] * s]


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def norm(a):
    return math.sqrt(dot(a, a))


def unit(a):
    n = norm(a)
    if n == 0.0:
        raise ValueError("zero vector")
    return mul(a, 1.0 / n)


# ---------------------------------------------------------------- 3x3 matrices

IDENTITY = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def mat_mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def mat_vec(m, v):
    return [m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2] for i in range(3)]


def rot(axis, degrees):
    """Rotation by `degrees` about `axis` (right-handed), Rodrigues' formula."""
    x, y, z = unit(axis)
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    t = 1.0 - c
    return [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]


def quat_matrix(q):
    """Rotation matrix of a quaternion [x, y, z, w] (glTF order)."""
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


# ---------------------------------------------------------------- skeleton


def load_skeleton(request):
    """The request's skeleton: a built-in name (data/skeletons/NAME.json) or
    an inline skeleton object."""
    skel = request.get("skeleton", "adult-50th")
    if isinstance(skel, str):
        path = os.path.join(REPO, "data", "skeletons", skel + ".json")
        with open(path) as f:
            skel = json.load(f)
    return skel


def forward_kinematics(skel, pose):
    """World (rotation, origin) of every joint for `pose` {joint: [deg, ...]};
    a joint missing from the pose, or a DOF missing from its list, is at 0."""
    joints = {j["name"]: j for j in skel["joints"]}
    frames = {}

    def frame(name):
        if name in frames:
            return frames[name]
        j = joints[name]
        if j.get("parent") is None:
            r_parent, p_parent = IDENTITY, [0.0, 0.0, 0.0]
        else:
            r_parent, p_parent = frame(j["parent"])
        origin = add(p_parent, mat_vec(r_parent, j["offset"]))
        r = r_parent
        angles = pose.get(name, [])
        for i, dof in enumerate(j.get("dofs", [])):
            q = angles[i] if i < len(angles) else 0.0
            r = mat_mul(r, rot(dof["axis"], q))
        frames[name] = (r, origin)
        return frames[name]

    for name in joints:
        frame(name)
    return frames


def limb_segments(skel, frames):
    """{limb name: (start, end, radius)} in the world frame."""
    out = {}
    for limb in skel["limbs"]:
        r, p = frames[limb["joint"]]
        a = add(p, mat_vec(r, limb["start"]))
        b = add(p, mat_vec(r, limb["end"]))
        out[limb["name"]] = (a, b, limb["radius"])
    return out


def arm_of(skel, name):
    for arm in skel.get("arms", []):
        if arm["name"] == name:
            return arm
    raise KeyError("no arm %r in the skeleton" % name)


def arm_chain(skel, arm, frames, limbs):
    """Points of the arm's axis: shoulder, elbow, wrist (if any), hand tip
    (the task's hand point: distal end of the hand limb, else of the forearm)."""
    pts = [frames[arm["shoulder"]][1], frames[arm["elbow"]][1]]
    if arm.get("wrist"):
        pts.append(frames[arm["wrist"]][1])
    tip_limb = arm.get("hand") or arm["lower"]
    pts.append(limbs[tip_limb][1])
    return pts


def arm_limbs(arm):
    return [n for n in (arm["upper"], arm["lower"], arm.get("hand")) if n]


# ---------------------------------------------------------------- the paper's angles


def sagittal_angle(shoulder, elbow):
    """Angle of shoulder->elbow projected on Y-Z to -Y, degrees, + forwards."""
    u = sub(elbow, shoulder)
    return math.degrees(math.atan2(u[2], -u[1]))


def angle_to_plane(shoulder, elbow, axis_point, axis_dir):
    """Angle (0..90 degrees) between the upper arm and the plane through the
    obstacle's axis line and the shoulder; None if the shoulder is on the axis."""
    n = cross(axis_dir, sub(shoulder, axis_point))
    if norm(n) < 1e-9:
        return None
    u = sub(elbow, shoulder)
    s = abs(dot(unit(n), u)) / norm(u)
    return math.degrees(math.asin(min(1.0, s)))


# ---------------------------------------------------------------- obstacles


def obstacle_geometry(ob):
    """World geometry of a request obstacle: a dict with `kind` and either
    `points` (3-D points whose projected hull is the outline), `segment` +
    `radius` (capsule), `centre` + `radius` (sphere) or `triangles` (mesh),
    and `axis` ((point, direction) or None)."""
    shape = ob["shape"]
    kind = shape["type"]
    r = quat_matrix(ob.get("rotation", [0, 0, 0, 1]))
    p = [float(c) for c in ob["position"]]

    def world(v):
        return add(p, mat_vec(r, v))

    g = {"id": ob["id"], "kind": kind, "centre": p, "axis": None}
    if kind in ("cylinder", "capsule"):
        h = shape["half_height"]
        a, b = world([0, -h, 0]), world([0, h, 0])
        g["segment"], g["radius"] = (a, b), shape["radius"]
        g["axis"] = (p, unit(sub(b, a)))
        if kind == "cylinder":
            pts = []
            for k in range(72):
                t = 2 * math.pi * k / 72
                for y in (-h, h):
                    pts.append(world([shape["radius"] * math.cos(t), y, shape["radius"] * math.sin(t)]))
            g["points"] = pts
    elif kind == "sphere":
        g["radius"] = shape["radius"]
    elif kind == "box":
        e = shape["half_extents"]
        g["points"] = [world([sx * e[0], sy * e[1], sz * e[2]]) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        longest = sorted(range(3), key=lambda i: -e[i])
        if e[longest[0]] > e[longest[1]]:  # a box has an axis only if one side is longest
            d = [0.0, 0.0, 0.0]
            d[longest[0]] = 1.0
            g["axis"] = (p, mat_vec(r, d))
    elif kind == "convex":
        g["points"] = [world(v) for v in shape["points"]]
    elif kind == "mesh":
        vs = [world(v) for v in shape["vertices"]]
        g["triangles"] = [[vs[i] for i in tri] for tri in shape["indices"]]
        g["points"] = vs
    else:
        raise ValueError("unknown obstacle shape %r" % kind)
    return g


def limb_obstacle(name, limbs):
    """A body limb hit in a self-collision, as capsule obstacle geometry."""
    a, b, radius = limbs[name]
    mid = mul(add(a, b), 0.5)
    axis = (mid, unit(sub(b, a))) if norm(sub(b, a)) > 0 else None
    return {"id": name, "kind": "limb", "centre": mid, "segment": (a, b), "radius": radius, "axis": axis}


# ---------------------------------------------------------------- 2-D helpers


def convex_hull(points):
    """Andrew's monotone chain; counter-clockwise, no repeated end point."""
    pts = sorted(set((round(x, 9), round(y, 9)) for x, y in points))
    if len(pts) <= 2:
        return pts

    def turn(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for q in pts:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in reversed(pts):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return lower[:-1] + upper[:-1]


def circle_points(c, r, n=48):
    return [(c[0] + r * math.cos(2 * math.pi * k / n), c[1] + r * math.sin(2 * math.pi * k / n)) for k in range(n)]


class View:
    """An orthographic view: `uv` maps a world point to (right, up) on the
    page in metres, `depth` grows towards the viewer."""

    def __init__(self, name, title, uv, depth, right_label, left_label):
        self.name, self.title = name, title
        self.uv, self.depth = uv, depth
        self.right_label, self.left_label = right_label, left_label


# Frontal: the viewer stands at +Z looking towards -Z, so the page's right is
# +X (the figure's left) and the figure's right arm (-X) is on the page's left.
FRONTAL = View(
    "frontal",
    "frontal plane X-Y, seen from the front (+Z)",
    lambda p: (p[0], p[1]),
    lambda p: p[2],
    "figure's left (+X)",
    "figure's right (-X)",
)
# Sagittal: the viewer stands at -X (the figure's right) looking towards +X,
# so the page's right is +Z, the figure's front.
SAGITTAL = View(
    "sagittal",
    "sagittal plane Y-Z, seen from the figure's right (-X)",
    lambda p: (p[2], p[1]),
    lambda p: -p[0],
    "front (+Z)",
    "back (-Z)",
)


def obstacle_outline(view, g):
    """The obstacle's projection: ("polygon", [(u, v)...]), ("circle", c, r)
    or ("triangles", [[(u, v) x3] ...]), in metres."""
    kind = g["kind"]
    if kind == "sphere":
        return ("circle", view.uv(g["centre"]), g["radius"])
    if kind in ("capsule", "limb"):
        a, b = (view.uv(q) for q in g["segment"])
        pts = circle_points(a, g["radius"]) + circle_points(b, g["radius"])
        return ("polygon", convex_hull(pts))
    if kind == "mesh":
        return ("triangles", [[view.uv(q) for q in tri] for tri in g["triangles"]])
    return ("polygon", convex_hull([view.uv(q) for q in g["points"]]))


def outline_points(outline):
    if outline[0] == "circle":
        return circle_points(outline[1], outline[2], 16)
    if outline[0] == "triangles":
        return [q for tri in outline[1] for q in tri]
    return outline[1]


def obstacle_depth(view, g, near):
    """Depth of the obstacle where it is nearest, on the page, to `near`
    (a world point: the corrected arm), for the painter's order."""
    if "segment" in g:
        a, b = g["segment"]
        pa, pb, pn = view.uv(a), view.uv(b), view.uv(near)
        d = (pb[0] - pa[0], pb[1] - pa[1])
        dd = d[0] * d[0] + d[1] * d[1]
        t = 0.0 if dd == 0 else max(0.0, min(1.0, ((pn[0] - pa[0]) * d[0] + (pn[1] - pa[1]) * d[1]) / dd))
        return view.depth(add(a, mul(sub(b, a), t)))
    return view.depth(g["centre"])


# ---------------------------------------------------------------- plan reading


def fmt(x, digits=1):
    return "n/a" if x is None else ("%.*f" % (digits, x))


def via_keyframes(plan):
    """[(correction index, correction, via keyframe, start keyframe, end
    keyframe)]: the start and end are the input keyframes bracketing the via
    posture's time."""
    kfs = plan["keyframes"]
    out = []
    for i, kf in enumerate(kfs):
        if not kf.get("inserted"):
            continue
        ci = kf["correction"]
        before = [k for k in kfs[:i] if not k.get("inserted")]
        after = [k for k in kfs[i + 1:] if not k.get("inserted")]
        out.append((ci, plan["corrections"][ci], kf, before[-1] if before else None, after[0] if after else None))
    return out


def joint_angles_text(skel, joint, angles):
    j = next(j for j in skel["joints"] if j["name"] == joint)
    return ", ".join("%s %.1f°" % (d["name"], angles[i] if i < len(angles) else 0.0) for i, d in enumerate(j.get("dofs", [])))


def analyse(skel, request, ci, corr, via, start, end):
    """Everything drawn and printed for one correction."""
    arm = arm_of(skel, corr["arm"])
    frames = forward_kinematics(skel, via["pose"])
    limbs = limb_segments(skel, frames)
    obstacles = {o["id"]: o for o in request.get("obstacles", [])}
    geoms = [obstacle_geometry(o) for o in request.get("obstacles", [])]
    hit = None
    if corr["obstacle"] in obstacles:
        hit = next(g for g in geoms if g["id"] == corr["obstacle"])
    elif corr["obstacle"] in limbs:  # self-collision: the obstacle is a body limb
        hit = limb_obstacle(corr["obstacle"], limbs)
        geoms.append(hit)
    chain = arm_chain(skel, arm, frames, limbs)
    shoulder, elbow = chain[0], chain[1]
    plane = None
    if hit is not None and hit["axis"] is not None:
        plane = angle_to_plane(shoulder, elbow, hit["axis"][0], hit["axis"][1])
    elbow_angles = via["pose"].get(arm["elbow"], [])
    others = []
    for label, kf in (("start", start), ("end", end)):
        if kf is None:
            continue
        f = forward_kinematics(skel, kf["pose"])
        others.append((label, kf, arm_chain(skel, arm, f, limb_segments(skel, f))))
    return {
        "index": ci,
        "corr": corr,
        "via": via,
        "arm": arm,
        "limbs": limbs,
        "chain": chain,
        "geoms": geoms,
        "hit": hit,
        "others": others,
        "elbow_flexion": elbow_angles[0] if elbow_angles else 0.0,
        "sagittal": sagittal_angle(shoulder, elbow),
        "plane": plane,
        "shoulder_text": joint_angles_text(skel, arm["shoulder"], via["pose"].get(arm["shoulder"], [])),
        "elbow_text": joint_angles_text(skel, arm["elbow"], elbow_angles),
    }


# ---------------------------------------------------------------- SVG


def esc(s):
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def bounds(view, items):
    """Page box (umin, umax, vmin, vmax) in metres covering the figure from the
    pelvis up (y 0.8 to 2.0 m), the start/end arms and the obstacles."""
    us, vs = [], []
    for it in items:
        for name, (a, b, r) in it["limbs"].items():
            if max(a[1], b[1]) + r < 0.8:
                continue  # below the drawn window: the legs
            for q in (a, b):
                u, v = view.uv(q)
                us += [u - r, u + r]
        for _, _, chain in it["others"]:
            for q in chain:
                u, v = view.uv(q)
                us.append(u)
                vs.append(v)
        for g in it["geoms"]:
            pts = outline_points(obstacle_outline(view, g))
            us += [q[0] for q in pts]
            vs += [q[1] for q in pts]
    umin, umax = min(us), max(us)
    vmin, vmax = min(vs + [0.8]), max(vs + [2.0])
    # Keep a huge obstacle (a floor, a wall) from shrinking the figure away.
    figure_u = [view.uv(q)[0] for it in items for q in it["chain"]]
    umin = max(umin, min(figure_u) - 1.0)
    umax = min(umax, max(figure_u) + 1.0)
    vmin, vmax = max(vmin, 0.0), min(vmax, 2.6)
    return umin - MARGIN, umax + MARGIN, vmin - MARGIN, vmax + MARGIN


def capsule_svg(pa, pb, r_px, colour, extra=""):
    if abs(pa[0] - pb[0]) < 1e-6 and abs(pa[1] - pb[1]) < 1e-6:
        return '<circle cx="%.2f" cy="%.2f" r="%.2f" fill="%s"%s/>' % (pa[0], pa[1], r_px, colour, extra)
    return '<line x1="%.2f" y1="%.2f" x2="%.2f" y2="%.2f" stroke="%s" stroke-width="%.2f" stroke-linecap="round"%s/>' % (
        pa[0], pa[1], pb[0], pb[1], colour, 2 * r_px, extra)


def panel_svg(view, it, box, x0, width, height):
    umin, umax, vmin, vmax = box
    draw_h = (vmax - vmin) * SCALE
    # centre the drawing horizontally when the panel is widened for the caption
    ox = x0 + (width - (umax - umin) * SCALE) / 2.0
    oy = TITLE_PX

    def px(world_point):
        u, v = view.uv(world_point)
        return (ox + (u - umin) * SCALE, oy + (vmax - v) * SCALE)

    def px2(uv):
        return (ox + (uv[0] - umin) * SCALE, oy + (vmax - uv[1]) * SCALE)

    corr, arm = it["corr"], it["arm"]
    clip = "clip-%s-%d" % (view.name, it["index"])
    out = ['<g id="correction-%d">' % it["index"]]
    out.append('<clipPath id="%s"><rect x="%.2f" y="%.2f" width="%.2f" height="%.2f"/></clipPath>' % (
        clip, x0, oy, width, draw_h))
    out.append('<rect x="%.2f" y="%.2f" width="%.2f" height="%.2f" fill="none" stroke="#999" stroke-width="1"/>' % (
        x0 + 0.5, 0.5, width - 1, height - 1))
    out.append('<text x="%.2f" y="17" font-family="%s" font-size="13" font-weight="bold">correction %d: %s</text>' % (
        x0 + 8, FONT, it["index"], esc(view.title)))
    out.append('<g clip-path="url(#%s)">' % clip)

    # Painter's order: limbs by the depth of their midpoint, each obstacle
    # by its depth where it is nearest to the corrected arm.
    arm_names = set(arm_limbs(arm))
    hit_limb = it["hit"]["id"] if it["hit"] is not None and it["hit"]["kind"] == "limb" else None
    near = mul(add(it["chain"][0], it["chain"][-1]), 0.5)
    drawables = []
    for name, (a, b, r) in it["limbs"].items():
        if name == hit_limb:
            continue  # drawn as the obstacle
        colour = ARM_COLOUR if name in arm_names else BODY_FILL
        drawables.append((view.depth(mul(add(a, b), 0.5)), "limb", (name, a, b, r, colour)))
    for g in it["geoms"]:
        drawables.append((obstacle_depth(view, g, near), "obstacle", g))
    drawables.sort(key=lambda d: d[0])
    labels = []  # (x, y, text, colour, font size, anchor) in pixels
    for _, what, data in drawables:
        if what == "limb":
            name, a, b, r, colour = data
            out.append(capsule_svg(px(a), px(b), r * SCALE, colour, ' data-limb="%s"' % esc(name)))
            continue
        g = data
        strong = it["hit"] is not None and g["id"] == it["hit"]["id"]
        attrs = 'fill="%s" fill-opacity="%s" stroke="%s" stroke-width="1.5"' % (
            OBSTACLE_FILL, "0.6" if strong else "0.3", OBSTACLE_STROKE)
        outline = obstacle_outline(view, g)
        if outline[0] == "circle":
            c = px2(outline[1])
            out.append('<circle cx="%.2f" cy="%.2f" r="%.2f" %s/>' % (c[0], c[1], outline[2] * SCALE, attrs))
        elif outline[0] == "triangles":
            for tri in outline[1]:
                out.append('<polygon points="%s" %s stroke-opacity="0.5"/>' % (
                    " ".join("%.2f,%.2f" % px2(q) for q in tri), attrs))
        else:
            out.append('<polygon points="%s" %s/>' % (" ".join("%.2f,%.2f" % px2(q) for q in outline[1]), attrs))
        if g["axis"] is not None and "segment" in g:
            a, b = px(g["segment"][0]), px(g["segment"][1])
            out.append('<line x1="%.2f" y1="%.2f" x2="%.2f" y2="%.2f" stroke="%s" stroke-width="1" stroke-dasharray="6 3 1 3"/>' % (
                a[0], a[1], b[0], b[1], OBSTACLE_STROKE))
        lab = px2(max(outline_points(outline), key=lambda q: (q[1], q[0])))
        labels.append((lab[0] + 4, lab[1] - 6, g["id"], OBSTACLE_STROKE, 12, "start"))

    # The via arm's axis and joints, then the start and end arms, on top.
    pts = [px(q) for q in it["chain"]]
    out.append('<polyline points="%s" fill="none" stroke="%s" stroke-width="1.2"/>' % (
        " ".join("%.2f,%.2f" % q for q in pts), ARM_AXIS))
    for q in pts[:-1]:
        out.append('<circle cx="%.2f" cy="%.2f" r="2.5" fill="%s"/>' % (q[0], q[1], ARM_AXIS))
    task_pt = pts[1] if corr["task"] == "elbow" else pts[-1]
    out.append('<circle cx="%.2f" cy="%.2f" r="5" fill="none" stroke="#000" stroke-width="1.5"/>' % task_pt)
    for label, kf, chain in it["others"]:
        colour = START_COLOUR if label == "start" else END_COLOUR
        q = [px(p) for p in chain]
        out.append('<polyline points="%s" fill="none" stroke="%s" stroke-width="2" stroke-dasharray="7 4" stroke-linejoin="round" stroke-opacity="0.8"/>' % (
            " ".join("%.2f,%.2f" % p for p in q), colour))
        # label beyond the hand tip, continuing the forearm's direction
        dx, dy = q[-1][0] - q[-2][0], q[-1][1] - q[-2][1]
        n = math.hypot(dx, dy) or 1.0
        dx, dy = dx / n, dy / n
        labels.append((q[-1][0] + 9 * dx, q[-1][1] + 9 * dy + 4, "%s t=%s" % (label, fmt(kf["time"], 2)), colour, 11,
                       "start" if dx >= 0 else "end"))
    # Labels last, on top of everything, moved inside the panel if needed
    # (text width estimated at 0.6 em per character).
    for x, y, text, colour, size, anchor in labels:
        w = 0.6 * size * len(text)
        left = x if anchor == "start" else x - w
        left = max(x0 + 4, min(left, x0 + width - 4 - w))
        y = max(oy + size, min(y, oy + draw_h - 20))
        out.append('<text x="%.2f" y="%.2f" font-family="%s" font-size="%d" fill="%s" stroke="#ffffff" '
                   'stroke-width="3" stroke-linejoin="round" paint-order="stroke">%s</text>' % (
                       left, y, FONT, size, colour, esc(text)))
    out.append("</g>")

    # Orientation labels and a 10 cm scale bar at the bottom of the drawing.
    yb = oy + draw_h - 8
    out.append('<text x="%.2f" y="%.2f" font-family="%s" font-size="11" fill="#555">&#8592; %s</text>' % (
        x0 + 8, yb, FONT, esc(view.left_label)))
    out.append('<text x="%.2f" y="%.2f" font-family="%s" font-size="11" fill="#555" text-anchor="end">%s &#8594;</text>' % (
        x0 + width - 8, yb, FONT, esc(view.right_label)))
    bx, by = x0 + width - 12 - 0.1 * SCALE, oy + 14
    out.append('<path d="M%.2f %.2f h%.2f M%.2f %.2f v6 M%.2f %.2f v6" stroke="#555" stroke-width="1.5"/>' % (
        bx, by, 0.1 * SCALE, bx, by - 3, bx + 0.1 * SCALE, by - 3))
    out.append('<text x="%.2f" y="%.2f" font-family="%s" font-size="11" fill="#555" text-anchor="middle">10 cm</text>' % (
        bx + 0.05 * SCALE, by + 16, FONT))

    y = oy + draw_h + 18
    for text, size in it["caption"]:
        out.append('<text x="%.2f" y="%.2f" font-family="%s" font-size="%d">%s</text>' % (
            x0 + 8, y, FONT, size, esc(text)))
        y += CAPTION_LINE_PX
    out.append("</g>")
    return "\n".join(out)


def wrap(text, size, width_px):
    """Split `text` at spaces into lines of at most `width_px` (0.6 em per
    character, generous for sans-serif fonts)."""
    limit = max(20, int(width_px / (0.6 * size)))
    lines, line = [], ""
    for word in text.split(" "):
        if line and len(line) + 1 + len(word) > limit:
            lines.append(line)
            line = word
        else:
            line = (line + " " + word) if line else word
    return lines + [line]


def caption(it, width_px):
    corr, arm = it["corr"], it["arm"]
    texts = [
        "t = %.3f s, %s arm, %s against %s, task: %s" % (corr["time"], corr["arm"], corr.get("limb", "?"), corr["obstacle"], corr["task"]),
        "divergence %s°, candidate %s of %d" % (fmt(corr.get("divergence_deg"), 2), corr.get("selected"), len(corr.get("candidates", []))),
        "via %s: %s" % (arm["shoulder"], it["shoulder_text"]),
        "via %s: %s" % (arm["elbow"], it["elbow_text"]),
        "upper arm to the vertical (sagittal, + forwards) %.1f°; to the plane of %s's axis and the shoulder %s°" % (
            it["sagittal"], corr["obstacle"], fmt(it["plane"])),
    ]
    return [(line, 12) for text in texts for line in wrap(text, 12, width_px - 16)]


def render(view, items):
    box = bounds(view, items)
    umin, umax, vmin, vmax = box
    width = max(MIN_PANEL_PX, (umax - umin) * SCALE)
    for it in items:
        it["caption"] = caption(it, width)
    lines = max(len(it["caption"]) for it in items)
    height = TITLE_PX + (vmax - vmin) * SCALE + 24 + CAPTION_LINE_PX * lines
    total_w = width * len(items)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<svg xmlns="http://www.w3.org/2000/svg" width="%.0f" height="%.0f" viewBox="0 0 %.0f %.0f">' % (
            total_w, height, total_w, height),
        '<rect x="0" y="0" width="%.0f" height="%.0f" fill="#ffffff"/>' % (total_w, height),
    ]
    for k, it in enumerate(items):
        out.append(panel_svg(view, it, box, k * width, width, height))
    out.append("</svg>")
    return "\n".join(out) + "\n"


def empty_svg(view, message):
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<svg xmlns="http://www.w3.org/2000/svg" width="600" height="60" viewBox="0 0 600 60">\n'
        '<rect width="600" height="60" fill="#ffffff"/>\n'
        '<text x="10" y="35" font-family="%s" font-size="13">%s: %s</text>\n</svg>\n' % (FONT, esc(view.title), esc(message))
    )


# ---------------------------------------------------------------- main


def main(argv):
    if len(argv) == 2 and argv[1] == "--selftest":
        selftest()
        print("selftest passed")
        return 0
    if len(argv) != 4:
        sys.stderr.write(__doc__.split("\n\n")[1] + "\n")
        return 2
    with open(argv[1]) as f:
        plan = json.load(f)
    with open(argv[2]) as f:
        request = json.load(f)
    prefix = argv[3]
    skel = load_skeleton(request)
    items = [analyse(skel, request, *v) for v in via_keyframes(plan)]
    for it in items:
        c = it["corr"]
        print(
            "correction %d: t=%.4f arm=%s limb=%s obstacle=%s task=%s divergence=%s deg | "
            "elbow flexion %.1f deg, upper arm to vertical (sagittal, + forwards) %.1f deg, "
            "upper arm to plane(%s axis, shoulder) %s deg"
            % (it["index"], c["time"], c["arm"], c.get("limb", "?"), c["obstacle"], c["task"], fmt(c.get("divergence_deg"), 2),
               it["elbow_flexion"], it["sagittal"], c["obstacle"], fmt(it["plane"]))
        )
    if not items:
        print("no corrections (plan status %s)" % plan.get("status"))
    for view in (FRONTAL, SAGITTAL):
        path = "%s-%s.svg" % (prefix, view.name)
        text = render(view, items) if items else empty_svg(view, "no corrections in this plan")
        with open(path, "w") as f:
            f.write(text)
        sys.stderr.write("wrote %s\n" % path)
    return 0


def close(a, b, tol=1e-9):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def selftest():
    skel = load_skeleton({})
    rest = forward_kinematics(skel, {})
    assert close(rest["r_shoulder"][1], [-0.2, 1.425, 0.0]), rest["r_shoulder"][1]
    assert close(rest["r_elbow"][1], [-0.2, 1.06, 0.0]), rest["r_elbow"][1]
    bent = forward_kinematics(skel, {"r_shoulder": [90, 0, 0], "r_elbow": [90, 0]})
    assert close(bent["r_elbow"][1], [-0.2, 1.425, 0.365]), bent["r_elbow"][1]
    assert close(bent["r_wrist"][1], [-0.2, 1.71, 0.365]), bent["r_wrist"][1]
    # Right-arm abduction raises the arm sideways, outwards (-X).
    abd = forward_kinematics(skel, {"r_shoulder": [0, 90, 0]})
    assert close(abd["r_elbow"][1], [-0.565, 1.425, 0.0]), abd["r_elbow"][1]
    # Angles: flexion 90 is 90 forwards of the vertical; rest is 0.
    assert abs(sagittal_angle(bent["r_shoulder"][1], bent["r_elbow"][1]) - 90) < 1e-9
    assert abs(sagittal_angle(rest["r_shoulder"][1], rest["r_elbow"][1])) < 1e-9
    ext = forward_kinematics(skel, {"r_shoulder": [-30, 0, 0]})
    assert abs(sagittal_angle(ext["r_shoulder"][1], ext["r_elbow"][1]) + 30) < 1e-9
    # A vertical axis in front of the shoulder: the hanging arm lies in the
    # plane, an arm abducted 90 is perpendicular to it.
    s = rest["r_shoulder"][1]
    assert abs(angle_to_plane(s, rest["r_elbow"][1], [-0.2, 1.0, 0.4], [0, 1, 0])) < 1e-9
    assert abs(angle_to_plane(s, abd["r_elbow"][1], [-0.2, 1.0, 0.4], [0, 1, 0]) - 90) < 1e-9
    # Quaternion [x, y, z, w]: 90 degrees about +X turns local +Y into +Z.
    assert close(mat_vec(quat_matrix([math.sqrt(0.5), 0, 0, math.sqrt(0.5)]), [0, 1, 0]), [0, 0, 1])
    # Views: the figure's right shoulder is on the page's left in the front
    # view, the bent arm's elbow is on the page's right (forwards) in the side view.
    assert FRONTAL.uv(rest["r_shoulder"][1])[0] < FRONTAL.uv(rest["l_shoulder"][1])[0]
    assert SAGITTAL.uv(bent["r_elbow"][1])[0] > SAGITTAL.uv(bent["r_shoulder"][1])[0]
    # Cylinder outline: a vertical cylinder is a rectangle in the front view
    # and a circle seen from above.
    g = obstacle_geometry({"id": "c", "shape": {"type": "cylinder", "radius": 0.04, "half_height": 0.5}, "position": [0, 1, 0]})
    hull = obstacle_outline(FRONTAL, g)[1]
    assert close([min(q[0] for q in hull), max(q[0] for q in hull), min(q[1] for q in hull), max(q[1] for q in hull)],
                 [-0.04, 0.04, 0.5, 1.5], 1e-6)
    top = View("top", "", lambda p: (p[0], p[2]), lambda p: p[1], "", "")
    assert all(abs(math.hypot(*q) - 0.04) < 1e-6 for q in obstacle_outline(top, g)[1])


if __name__ == "__main__":
    sys.exit(main(sys.argv))
