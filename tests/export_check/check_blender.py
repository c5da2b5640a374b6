"""Checks BVH exports with Blender's own importer (`bpy` from PyPI, run
headless) against the JSON answer of the same request.

Usage: python check_blender.py SKELETON.json [--gltf REQUEST.json FILE.glb]... (PLAN.json FILE.bvh)...

Each .glb (`viapoint plan --gltf` of REQUEST.json) is imported with
`bpy.ops.import_scene.gltf`, Blender's own glTF importer, and must give one
armature with one bone per joint, the actions `corrected` and `original`,
and one mesh object per obstacle of the request (named by its id).

For each pair, as in check_bvh.py, PLAN.json is the answer of `viapoint
plan` with `include_frames` and its samples on the BVH's frames. The file
is imported with `bpy.ops.import_anim.bvh` (scale 1, Blender's default axes:
BVH's +Y up becomes Blender's +Z up), and then:

- the armature has one bone per joint of the skeleton, with its name;
- the action holds one key per BVH frame, as many as the answer's frames;
- at every frame, the head of every pose bone, in world coordinates, is the
  joint's origin by a forward kinematics written here from the contract
  (each joint turned by its DOFs' rotations in declared order, after its
  offset; the root placed by the frame's `root`) of the answer's angles,
  to TOLERANCE_M.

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


def check(bpy, skeleton, plan_path, bvh_path):
    with open(plan_path) as f:
        frames = json.load(f)["frames"]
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
    print(f"{bvh_path}: {len(bones)} bones, {keys} frames, bone heads within {worst * 1000:.4f} mm")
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
    pairs = args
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
    for plan_path, bvh_path in zip(pairs[::2], pairs[1::2]):
        try:
            errors = check(bpy, skeleton, plan_path, bvh_path)
        except Exception as e:  # Blender's importer failing is what this checks
            errors = [f"{type(e).__name__}: {e}"]
        if errors:
            failed += 1
            print(f"{bvh_path}: FAILED in Blender {bpy.app.version_string}\n  " + "\n  ".join(errors))
    print(f"{len(glbs) + len(pairs) // 2 - failed} passed, {failed} failed (Blender {bpy.app.version_string})")
    return 1 if failed else 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
