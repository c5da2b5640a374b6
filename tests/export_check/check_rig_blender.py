"""A rig no one here wrote, in and out of Blender 4.2 (`bpy` from PyPI).

    python check_rig_blender.py make SHOT.glb [mixamo]
        Blender's own Rigify human meta-rig, skinned to a simple body (a box
        along each bone, weight 1), its right arm keyed at two frames so that
        the forearm sweeps through a pole; the pole marked as an obstacle by
        its custom property; exported by Blender's glTF exporter (custom
        properties on, keyframes not sampled). With `mixamo`, the same rig
        with its bones renamed as Mixamo names them (`mixamorig:RightArm`, …).

    python check_rig_blender.py check SHOT.glb CORRECTED.glb
        CORRECTED.glb (SHOT.glb planned by viapoint, `--map rigify`) must hold
        SHOT.glb's BIN chunk byte for byte and its nodes, with a via-point
        node past the pole added (planned with `--map rigify` or
        `--map mixamo`), and imported by Blender's glTF
        importer must give the meta-rig with an action `corrected`, in
        which — at every frame of Blender's own evaluation of the armature —
        the right arm's capsules (upper arm, forearm, hand, at the radii of
        the figure the plan was made with, `extras.viapoint_figure`) are at
        least the plan's clearance from the pole.

Ends with os._exit: bpy's interpreter teardown can hang in a headless run.
"""

import json
import math
import os
import struct
import sys

import bpy
from mathutils import Matrix, Quaternion, Vector

# The pole, in Blender's frame (Z up, the rig facing -Y): where the right
# forearm's forward sweep crosses x = -0.62 half-way (it starts 0.11 m
# behind it and ends 0.17 m in front), so only the motion between the keys
# goes through it. POLE_AT="x,y,z" moves it, to try another scene by hand.
POLE = {
    "radius": 0.03,
    "depth": 0.6,
    "location": tuple(float(x) for x in os.environ.get("POLE_AT", "-0.62,-0.05,1.35").split(",")),
}
ARM = ["upper_arm.R", "forearm.R", "hand.R"]
BODY = ["spine", "spine.001", "spine.002", "spine.003", "spine.004", "spine.005", "spine.006",
        "shoulder.R", "shoulder.L", "upper_arm.R", "forearm.R", "hand.R", "upper_arm.L", "forearm.L", "hand.L",
        "thigh.R", "shin.R", "foot.R", "thigh.L", "shin.L", "foot.L"]
# The meta-rig's bones as Mixamo names them (the `mixamo` variant).
MIXAMO = {"spine": "Hips", "spine.001": "Spine", "spine.002": "Spine1", "spine.003": "Spine2", "spine.004": "Neck",
          "spine.006": "Head", "shoulder.R": "RightShoulder", "upper_arm.R": "RightArm", "forearm.R": "RightForeArm",
          "hand.R": "RightHand", "shoulder.L": "LeftShoulder", "upper_arm.L": "LeftArm", "forearm.L": "LeftForeArm",
          "hand.L": "LeftHand", "thigh.R": "RightUpLeg", "shin.R": "RightLeg", "foot.R": "RightFoot",
          "thigh.L": "LeftUpLeg", "shin.L": "LeftLeg", "foot.L": "LeftFoot"}
# Forward flexion of the right upper arm at the last key, degrees.
REACH_DEG = 80.0
# Allowed shortfall of Blender's evaluation against the planner's, metres:
# the file's LINEAR samples at 30 Hz between the planner's spline points.
PLAYBACK_SLACK_M = 0.001


def fail(msg):
    print("FAILED: " + msg, flush=True)
    os._exit(1)


def glb_chunks(path):
    data = open(path, "rb").read()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data), path
    jlen, _ = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20:20 + jlen])
    at = 20 + jlen
    bin_chunk = b""
    if at < len(data):
        blen, _ = struct.unpack_from("<II", data, at)
        bin_chunk = data[at + 8:at + 8 + blen]
    return doc, bin_chunk


def box(mesh_verts, faces, groups, head, tail, half, group):
    axis = (tail - head).normalized()
    side = axis.cross(Vector((0, 0, 1)) if abs(axis.z) < 0.9 else Vector((1, 0, 0))).normalized() * half
    up = axis.cross(side).normalized() * half
    base = len(mesh_verts)
    for end in (head, tail):
        for s, u in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            mesh_verts.append(end + side * s + up * u)
    for a, b, c, d in ((0, 1, 2, 3), (4, 7, 6, 5), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)):
        faces.append((base + a, base + b, base + c, base + d))
    groups.setdefault(group, []).extend(range(base, base + 8))


def make(out, variant):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_enable(module="rigify")
    bpy.ops.object.armature_human_metarig_add()
    rig = bpy.context.active_object
    bones = rig.data.bones
    name = lambda n: n
    if variant == "mixamo":
        for old, new in MIXAMO.items():
            bones[old].name = "mixamorig:" + new
        name = lambda n: "mixamorig:" + MIXAMO[n] if n in MIXAMO else n

    verts, faces, groups = [], [], {}
    for n in map(name, BODY):
        b = bones[n]
        box(verts, faces, groups, b.head_local.copy(), b.tail_local.copy(), 0.03, n)
    mesh = bpy.data.meshes.new("body")
    mesh.from_pydata([tuple(v) for v in verts], [], faces)
    body = bpy.data.objects.new("body", mesh)
    bpy.context.scene.collection.objects.link(body)
    for n, idx in groups.items():
        body.vertex_groups.new(name=n).add(idx, 1.0, "REPLACE")
    # Deformed by the armature but not parented to it: a glTF skinned mesh
    # is a root node (parent transforms do not move it, validators warn).
    body.modifiers.new("Armature", "ARMATURE").object = rig

    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.mesh.primitive_cylinder_add(radius=POLE["radius"], depth=POLE["depth"], location=POLE["location"])
    pole = bpy.context.active_object
    pole.name = "pole"
    pole["viapoint"] = "obstacle"

    scene = bpy.context.scene
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, 25
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="POSE")
    upper = rig.pose.bones[name("upper_arm.R")]
    upper.rotation_mode = "QUATERNION"
    rest = bones[name("upper_arm.R")].matrix_local.to_quaternion()
    # The upper arm turned forwards about the armature's -X (Blender's
    # front is -Y), as a bone-local rotation: rest⁻¹ · D · rest.
    reach = Quaternion(Vector((-1, 0, 0)), math.radians(REACH_DEG))
    for frame, turn in ((1, Quaternion()), (25, rest.inverted() @ reach @ rest)):
        upper.rotation_quaternion = turn
        upper.keyframe_insert("rotation_quaternion", frame=frame)
    bpy.ops.object.mode_set(mode="OBJECT")
    rig.animation_data.action.name = "reach"

    # [blender-export-rig]
    bpy.ops.export_scene.gltf(filepath=out, export_format="GLB", export_extras=True, export_force_sampling=False)
    # [end blender-export-rig]
    print(f"wrote {out}", flush=True)


def segment_distance(p0, p1, q0, q1):
    """Distance between segments p0p1 and q0q1 (closest points by clamped search)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1.dot(d1), d2.dot(d2), d2.dot(r)
    if a <= 1e-12:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = d1.dot(r)
        b = d1.dot(d2)
        denom = a * e - b * b
        s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 1e-12 else 0.0
        t = (b * s + f) / e
        if t < 0.0:
            t, s = 0.0, min(max(-c / a, 0.0), 1.0)
        elif t > 1.0:
            t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return ((p0 + d1 * s) - (q0 + d2 * t)).length


def check(shot, corrected):
    doc0, bin0 = glb_chunks(shot)
    doc, bin1 = glb_chunks(corrected)
    if bin1[:len(bin0)] != bin0:
        fail("the BIN chunk's bytes changed")
    for key in ("meshes", "skins", "materials"):
        if doc.get(key) != doc0.get(key):
            fail(f"{key} changed")
    # Nodes and the scene's roots: the file's, then the via points added.
    if doc["nodes"][:len(doc0["nodes"])] != doc0["nodes"]:
        fail("nodes changed")
    roots0 = doc0["scenes"][doc0.get("scene", 0)]["nodes"]
    if doc["scenes"][doc.get("scene", 0)]["nodes"][:len(roots0)] != roots0:
        fail("the scene's nodes changed")
    vias = [n for n in doc["nodes"][len(doc0["nodes"]):] if n.get("extras", {}).get("viapoint") == "via point"]
    if not any("past pole" in n.get("name", "") for n in vias):
        fail(f"no via point past the pole among {[n.get('name') for n in vias]}")
    plan = doc["extras"]["viapoint_plan"]
    figure = doc["extras"]["viapoint_figure"]
    if plan["status"] != "collision_free" or not plan["corrections"]:
        fail(f"plan {plan['status']} with {len(plan['corrections'])} corrections")
    radius = {l["name"]: l["radius"] for l in figure["limbs"]}
    hand_len = next(abs(l["end"][1] - l["start"][1]) for l in figure["limbs"] if l["name"] == "r_hand")
    clearance = 0.005

    bpy.ops.wm.read_factory_settings(use_empty=True)
    # [blender-import-rig]
    bpy.ops.import_scene.gltf(filepath=corrected)
    rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    action = next((a for a in bpy.data.actions if a.name.startswith("corrected")), None)
    # [end blender-import-rig]
    mixamo = "mixamorig:RightArm" in rig.data.bones
    bone = {n: ("mixamorig:" + MIXAMO[n] if mixamo else n) for n in ("upper_arm.R", "forearm.R", "hand.R")}
    pole = next(o for o in bpy.data.objects if o.name.startswith("pole"))
    actions = [a.name for a in bpy.data.actions]
    if action is None:
        fail(f"no action 'corrected' among {actions}")
    original = next((a for a in bpy.data.actions if a.name.startswith("reach")), None)
    if original is None:
        fail(f"no action 'reach' among {actions}")

    def closest(act):
        """The arm capsule nearest the pole over every frame of `act`: (gap, limb, frame)."""
        rig.animation_data.action = act
        # The pole's axis in the world: its local Z in Blender's frame.
        half = POLE["depth"] / 2
        p_lo = pole.matrix_world @ Vector((0, 0, -half))
        p_hi = pole.matrix_world @ Vector((0, 0, half))
        pb = rig.pose.bones
        rest_fore = (rig.data.bones[bone["hand.R"]].head_local - rig.data.bones[bone["forearm.R"]].head_local).normalized()
        rest_hand = rig.matrix_world.to_quaternion() @ rig.data.bones[bone["hand.R"]].matrix_local.to_quaternion()
        start, end = (int(x) for x in act.frame_range)
        best = (math.inf, None, None)
        for frame in range(start, end + 1):
            bpy.context.scene.frame_set(frame)
            w = rig.matrix_world
            shoulder = w @ pb[bone["upper_arm.R"]].head
            elbow = w @ pb[bone["forearm.R"]].head
            wrist = w @ pb[bone["hand.R"]].head
            # The figure's hand: the forearm's rest direction turned as the
            # hand bone turned from its rest.
            turn = (w.to_quaternion() @ pb[bone["hand.R"]].matrix.to_quaternion()) @ rest_hand.inverted()
            tip = wrist + turn @ (w.to_3x3() @ rest_fore).normalized() * hand_len
            for limb, a, b in (("r_upper_arm", shoulder, elbow), ("r_forearm", elbow, wrist), ("r_hand", wrist, tip)):
                gap = segment_distance(a, b, p_lo, p_hi) - POLE["radius"] - radius[limb]
                if gap < best[0]:
                    best = (gap, limb, frame)
        return best

    before = closest(original)
    print(f"{shot}: action {original.name}: {before[1]} {before[0] * 1000:.2f} mm from the pole at frame {before[2]}",
          flush=True)
    if before[0] >= 0:
        fail("the original motion does not pass through the pole: the check would show nothing")
    closest_gap = closest(action)
    start, end = (int(x) for x in action.frame_range)
    closest = closest_gap
    print(f"{corrected}: action {action.name} frames {start}-{end}; closest: {closest[1]} "
          f"{closest[0] * 1000:.2f} mm from the pole at frame {closest[2]} (clearance {clearance * 1000:.1f} mm)",
          flush=True)
    if closest[0] < clearance - PLAYBACK_SLACK_M:
        fail("the corrected arm comes closer to the pole than the clearance")


if __name__ == "__main__":
    try:
        if sys.argv[1] == "make":
            make(sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else "rigify")
        else:
            check(sys.argv[2], sys.argv[3])
    except Exception as e:  # a failure must end the run, not hang it
        import traceback
        traceback.print_exc()
        fail(str(e))
    sys.stdout.flush()
    os._exit(0)
