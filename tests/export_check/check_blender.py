"""Checks BVH exports with Blender's own importer (`bpy` from PyPI, run
headless) against the JSON answer of the same request.

Usage: python check_blender.py SKELETON.json [--gltf REQUEST.json FILE.glb]... (REQUEST.json PLAN.json FILE.bvh)...

Each .glb (`viapoint plan --gltf` of REQUEST.json) is imported with
`bpy.ops.import_scene.gltf`, Blender's own glTF importer, and must give one
armature with one bone per joint, the actions `corrected` and `original`,
and one mesh object per obstacle of the request (named by its id).

For each triple, as in check_bvh.py, PLAN.json is the answer (of REQUEST.json) of `viapoint
plan` with `include_frames` and its samples on the BVH's frames. The file
is imported with `bpy.ops.import_anim.bvh` (scale 1, Blender's default axes:
BVH's +Y up becomes Blender's +Z up), and then:

- the armature has one bone per joint of the skeleton, with its name;
- the action holds one key per BVH frame, as many as the answer's frames;
- at every frame, the head of every pose bone, in world coordinates, is the
  joint's origin by a forward kinematics written here from the contract
  (each joint turned by its DOFs' rotations in declared order, after its
  offset; the root placed by the frame's `root`) of the answer's angles,
  to TOLERANCE_M;
- where the answer is `collision_free`, at every frame every limb's
  capsule, placed by Blender's evaluation of the armature (each bone's pose
  relative to its rest applied to the limb's segment at rest), keeps the
  request's `clearance` from every obstacle of a primitive shape (cylinder,
  sphere, box, capsule), to TOLERANCE_M: the corrected motion is clear in
  the tool the animator opens it in. The distance from a segment to a
  convex shape is convex along the segment, so its minimum is found by a
  ternary search to well under a micrometre.

bpy 4.2 crashes when the interpreter exits, so the script ends with
`os._exit`, after flushing its output.
"""

import contextlib
import io
import json
import math
import os
import sys

# Blender stores poses in single precision: a few micrometres at most over
# a figure's size.
TOLERANCE_M = 1e-4


def quaternion(axis, degrees):
    """The unit quaternion [x, y, z, w] of a turn about a unit axis."""
    h = math.radians(degrees) / 2
    s = math.sin(h)
    return [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(h)]


def multiply(a, b):
    """The quaternion product a·b."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz]


def rotate(q, v):
    """v turned by the unit quaternion q."""
    x, y, z, w = multiply(multiply(q, [v[0], v[1], v[2], 0.0]), [-q[0], -q[1], -q[2], q[3]])
    return [x, y, z]


def origins(skeleton, frame):
    """World origin of every joint at one frame of the answer."""
    joints = {j["name"]: j for j in skeleton["joints"]}
    world = {}

    def place(name):
        if name in world:
            return world[name]
        j = joints[name]
        if j["parent"] is None:
            placed = frame.get("root") or {"position": [0.0, 0.0, 0.0], "rotation": [0.0, 0.0, 0.0, 1.0]}
            at = [a + b for a, b in zip(rotate(placed["rotation"], j["offset"]), placed["position"])]
            turn = placed["rotation"]
        else:
            parent_at, parent_turn = place(j["parent"])
            at = [a + b for a, b in zip(parent_at, rotate(parent_turn, j["offset"]))]
            turn = parent_turn
        for dof, angle in zip(j.get("dofs", []), frame["pose"].get(name, [])):
            turn = multiply(turn, quaternion(dof["axis"], angle))
        world[name] = (at, turn)
        return world[name]

    return {name: place(name)[0] for name in joints}


def to_blender(v):
    """BVH's (x, y, z), +Y up, as Blender's (x, −z, y), +Z up."""
    return (v[0], -v[2], v[1])


def point_to_shape(p, obstacle):
    """Distance from point p (request axes) to a primitive obstacle, or
    None for a shape this check does not measure."""
    shape = obstacle["shape"]
    c = obstacle.get("position", [0.0, 0.0, 0.0])
    x, y, z, w = obstacle.get("rotation", [0.0, 0.0, 0.0, 1.0])
    # Into the obstacle's frame: the inverse rotation of p − c.
    q = (-x, -y, -z, w)
    local = rotate(q, [p[i] - c[i] for i in range(3)])
    kind = shape["type"]
    if kind == "sphere":
        return math.hypot(*local) - shape["radius"]
    if kind == "capsule":
        h = shape["half_height"]
        along = max(-h, min(h, local[1]))
        return math.hypot(local[0], local[1] - along, local[2]) - shape["radius"]
    if kind == "cylinder":
        radial = math.hypot(local[0], local[2]) - shape["radius"]
        axial = abs(local[1]) - shape["half_height"]
        return math.hypot(max(radial, 0.0), max(axial, 0.0)) + min(max(radial, axial), 0.0)
    if kind == "box":
        d = [abs(local[i]) - shape["half_extents"][i] for i in range(3)]
        return math.hypot(*(max(v, 0.0) for v in d)) + min(max(d), 0.0)
    return None


def segment_to_shape(a, b, obstacle):
    """Smallest distance from segment a–b to the obstacle (convex along it)."""
    at = lambda s: point_to_shape([a[i] + s * (b[i] - a[i]) for i in range(3)], obstacle)
    if at(0.0) is None:
        return None
    lo, hi = 0.0, 1.0
    for _ in range(80):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if at(m1) <= at(m2):
            hi = m2
        else:
            lo = m1
    return min(at(0.0), at(1.0), at(0.5 * (lo + hi)))


def clearance_in_blender(arm, skeleton, request, scene, frames):
    """The smallest obstacle distance of any limb capsule at any frame, as
    Blender places the limbs, with where; None when nothing is measured."""
    import mathutils

    limbs = skeleton["limbs"]
    obstacles = request.get("obstacles", [])
    worst = None
    for f in range(len(frames)):
        scene.frame_set(1 + f)
        for limb in limbs:
            bone = arm.data.bones[limb["joint"]]
            pose = arm.pose.bones[limb["joint"]]
            # A point carried by the bone, from its rest place to its pose.
            moved = arm.matrix_world @ pose.matrix @ bone.matrix_local.inverted()
            ends = []
            for local in (limb["start"], limb["end"]):
                rest = bone.head_local + mathutils.Vector(to_blender(local))
                p = moved @ rest
                # Back to the request's axes: Blender's (x, y, z) is BVH's (x, z, −y).
                ends.append((p.x, p.z, -p.y))
            for obstacle in obstacles:
                d = segment_to_shape(ends[0], ends[1], obstacle)
                if d is None:
                    continue
                d -= limb["radius"]
                if worst is None or d < worst[0]:
                    worst = (d, limb["name"], obstacle["id"], f)
    return worst


def check(bpy, skeleton, request_path, plan_path, bvh_path):
    with open(plan_path) as f:
        answer = json.load(f)
    frames = answer["frames"]
    with open(request_path) as f:
        request = json.load(f)
    # The importer narrates every file on stdout: kept for a failure only.
    narration = io.StringIO()
    with contextlib.redirect_stdout(narration):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        # The steps docs/engines.md quotes (tests/it/docs_true.rs holds them equal):
        # [blender-import-bvh]
        result = bpy.ops.import_anim.bvh(filepath=bvh_path, global_scale=1.0, frame_start=1, use_fps_scale=False,
                                         update_scene_fps=True, update_scene_duration=True)
        # [end blender-import-bvh]
    if result != {"FINISHED"}:
        return [f"import_anim.bvh answered {result}", narration.getvalue()]
    armatures = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if len(armatures) != 1:
        return [f"{len(armatures)} armatures imported"]
    arm = armatures[0]
    errors = []
    names = sorted(j["name"] for j in skeleton["joints"])
    bones = sorted(b.name for b in arm.data.bones)
    if bones != names:
        errors.append(f"bones {bones} are not the skeleton's joints {names}")
        return errors
    action = arm.animation_data.action if arm.animation_data else None
    keys = max((len(c.keyframe_points) for c in action.fcurves), default=0) if action else 0
    if keys != len(frames):
        errors.append(f"{keys} keys for {len(frames)} frames in the answer")
        return errors
    scene = bpy.context.scene
    worst = 0.0
    for f, frame in enumerate(frames):
        scene.frame_set(1 + f)
        want = origins(skeleton, frame)
        for name, (x, y, z) in want.items():
            head = arm.matrix_world @ arm.pose.bones[name].head
            # BVH's (x, y, z), +Y up, is Blender's (x, −z, y), +Z up.
            worst = max(worst, math.dist((head.x, head.y, head.z), (x, -z, y)))
    if worst > TOLERANCE_M:
        errors.append(f"a bone head {worst * 1000:.4f} mm from the answer's forward kinematics")
    clear = ""
    if answer.get("status") == "collision_free":
        clearance = request.get("options", {}).get("clearance", 0.005)
        closest = clearance_in_blender(arm, skeleton, request, scene, frames)
        if closest is not None:
            d, limb, obstacle, f = closest
            clear = f", limbs at least {d * 1000:.2f} mm from the obstacles ({limb} to {obstacle} at frame {f})"
            if d < clearance - TOLERANCE_M:
                errors.append(f"{limb} within {d * 1000:.3f} mm of {obstacle} at frame {f}, under the clearance")
    print(f"{bvh_path}: {len(bones)} bones, {keys} frames, bone heads within {worst * 1000:.4f} mm{clear}")
    return errors


def check_gltf(bpy, skeleton, glb_path, obstacles):
    narration = io.StringIO()
    with contextlib.redirect_stdout(narration), contextlib.redirect_stderr(narration):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        # [blender-import-gltf]
        result = bpy.ops.import_scene.gltf(filepath=glb_path)
        # [end blender-import-gltf]
    if result != {"FINISHED"}:
        return [f"import_scene.gltf answered {result}", narration.getvalue()]
    errors = []
    armatures = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if len(armatures) != 1:
        return [f"{len(armatures)} armatures imported"]
    bones = len(armatures[0].data.bones)
    if bones != len(skeleton["joints"]):
        errors.append(f"{bones} bones for {len(skeleton['joints'])} joints")
    actions = sorted(a.name.split("_")[0] for a in bpy.data.actions)
    if not {"corrected", "original"} <= set(actions):
        errors.append(f"actions {actions}, not corrected and original")
    meshes = {o.name for o in bpy.context.scene.objects if o.type == "MESH"}
    missing = [o for o in obstacles if o not in meshes]
    if missing:
        errors.append(f"no mesh object for obstacles {missing} (meshes {sorted(meshes)})")
    print(f"{glb_path}: 1 armature of {bones} bones, actions {', '.join(actions)}, {len(obstacles)} obstacle(s)")
    return errors


def main():
    import bpy  # imported here: loading it takes a few seconds

    with open(sys.argv[1]) as f:
        skeleton = json.load(f)
    args = sys.argv[2:]
    glbs = []
    while args and args[0] == "--gltf":
        glbs.append((args[1], args[2]))
        args = args[3:]
    triples = args
    failed = 0
    for request_path, glb_path in glbs:
        with open(request_path) as f:
            obstacles = [o["id"] for o in json.load(f).get("obstacles", [])]
        try:
            errors = check_gltf(bpy, skeleton, glb_path, obstacles)
        except Exception as e:  # Blender's importer failing is what this checks
            errors = [f"{type(e).__name__}: {e}"]
        if errors:
            failed += 1
            print(f"{glb_path}: FAILED in Blender {bpy.app.version_string}\n  " + "\n  ".join(errors))
    for request_path, plan_path, bvh_path in zip(triples[::3], triples[1::3], triples[2::3]):
        try:
            errors = check(bpy, skeleton, request_path, plan_path, bvh_path)
        except Exception as e:  # Blender's importer failing is what this checks
            errors = [f"{type(e).__name__}: {e}"]
        if errors:
            failed += 1
            print(f"{bvh_path}: FAILED in Blender {bpy.app.version_string}\n  " + "\n  ".join(errors))
    print(f"{len(glbs) + len(triples) // 3 - failed} passed, {failed} failed (Blender {bpy.app.version_string})")
    return 1 if failed else 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
