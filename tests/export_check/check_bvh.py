"""Checks BVH exports with an independent reader (the `bvh` package from
PyPI) against the JSON answer of the same request.

Usage: check_bvh.py SKELETON.json RATE_HZ (PLAN.json FILE.bvh)...

For each pair: PLAN.json is the answer of `viapoint plan` for a request
whose `options.frames` puts its samples on the BVH's frames (one every
1/RATE_HZ s) and with `include_frames`, so the answer's `frames` are the
poses the BVH must hold. The reader's view of the file must then be the
skeleton (names, nesting, offsets) and, frame by frame, channel by channel,
the answer's angles to 1e-6 degrees, with the sign of each DOF's axis.
Every joint has three rotation channels, as Blender and MotionBuilder
require: its DOFs' axes in declared order, then the axes it has no DOF
about, in X, Y, Z order, always 0.
"""

import json
import math
import sys

from bvh import Bvh

TOLERANCE_DEG = 1e-6
AXES = {(1, 0, 0): ("X", 1), (-1, 0, 0): ("X", -1), (0, 1, 0): ("Y", 1),
        (0, -1, 0): ("Y", -1), (0, 0, 1): ("Z", 1), (0, 0, -1): ("Z", -1)}


def quaternion_matrix(q):
    """The rotation matrix of a unit quaternion [x, y, z, w]."""
    x, y, z, w = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def euler_matrix(channels, degrees):
    """BVH's rotation of a joint: the product of its rotation channels in
    the order listed, each about its axis."""
    out = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    for channel, angle in zip(channels, degrees):
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        r = {"X": [[1, 0, 0], [0, c, -s], [0, s, c]],
             "Y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
             "Z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[channel[0]]
        out = [[sum(out[i][k] * r[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    return out


def check(skeleton, rate, plan_path, bvh_path):
    with open(plan_path) as f:
        plan = json.load(f)
    with open(bvh_path) as f:
        clip = Bvh(f.read())
    errors = []
    joints = {j["name"]: j for j in skeleton["joints"]}
    names = clip.get_joints_names()
    if sorted(names) != sorted(joints):
        errors.append(f"joints {sorted(names)} are not the skeleton's {sorted(joints)}")
        return errors
    for name in names:
        j = joints[name]
        parent = clip.joint_parent(name)
        if (parent.name if parent else None) != j["parent"]:
            errors.append(f"{name}: parent {parent} instead of {j['parent']}")
        offset = clip.joint_offset(name)
        want = (0.0, 0.0, 0.0) if j["parent"] is None else tuple(j["offset"])
        if max(abs(a - b) for a, b in zip(offset, want)) > 1e-12:
            errors.append(f"{name}: OFFSET {offset} instead of {want}")
    frames = plan["frames"]
    if clip.nframes != len(frames) or len(clip.frames) != len(frames):
        errors.append(f"{clip.nframes} frames ({len(clip.frames)} lines) for {len(frames)} in the answer")
        return errors
    if abs(clip.frame_time - 1.0 / rate) > 1e-12:
        errors.append(f"frame time {clip.frame_time} instead of {1.0 / rate}")
    worst = 0.0
    root = next(n for n in names if joints[n]["parent"] is None)
    for f, frame in enumerate(frames):
        pos = clip.frame_joint_channels(f, root, ["Xposition", "Yposition", "Zposition"])
        placed = frame.get("root")
        if placed is None:
            if max(abs(a - b) for a, b in zip(pos, joints[root]["offset"])) > 1e-12:
                errors.append(f"frame {f}: root at {pos}, not at its rest offset")
        else:
            # The figure placed in the world: the root joint at the placement
            # of its rest offset, turned by the placement's rotation (the
            # root joint has no DOFs of its own in these scenes).
            turn = quaternion_matrix(placed["rotation"])
            want = [sum(turn[i][k] * joints[root]["offset"][k] for k in range(3)) + placed["position"][i]
                    for i in range(3)]
            if max(abs(a - b) for a, b in zip(pos, want)) > 1e-9:
                errors.append(f"frame {f}: root at {pos}, not at the placement's {want}")
            order = [c for c in clip.joint_channels(root) if c.endswith("rotation")]
            got = euler_matrix(order, clip.frame_joint_channels(f, root, order))
            if max(abs(got[i][k] - turn[i][k]) for i in range(3) for k in range(3)) > 1e-9:
                errors.append(f"frame {f}: root turned {got}, not by the placement's {turn}")
        for name, angles in frame["pose"].items():
            dofs = joints[name].get("dofs", [])
            channels = clip.joint_channels(name)
            for dof, angle in zip(dofs, angles):
                axis, sign = AXES[tuple(dof["axis"])]
                value = clip.frame_joint_channel(f, name, axis + "rotation")
                worst = max(worst, abs(value - sign * angle))
            rotations = [c for c in channels if c.endswith("rotation")]
            if name != root:
                axes = [AXES[tuple(d["axis"])][0] for d in dofs]
                want = axes + [a for a in "XYZ" if a not in axes]
                if rotations != [a + "rotation" for a in want]:
                    errors.append(f"{name}: channels {channels}, not {want} for its DOFs {axes}")
                for pad in want[len(axes):]:
                    value = clip.frame_joint_channel(f, name, pad + "rotation")
                    if value != 0.0:
                        errors.append(f"frame {f}: {name}'s {pad}rotation, no DOF of it, is {value}")
    if worst > TOLERANCE_DEG:
        errors.append(f"largest angle difference {worst}° exceeds {TOLERANCE_DEG}°")
    print(f"{bvh_path}: {len(names)} joints, {clip.nframes} frames at {1 / clip.frame_time:.6g} Hz, "
          f"largest angle difference {worst:.3g}°")
    return errors


def main():
    with open(sys.argv[1]) as f:
        skeleton = json.load(f)
    rate = float(sys.argv[2])
    pairs = sys.argv[3:]
    failed = 0
    for plan_path, bvh_path in zip(pairs[::2], pairs[1::2]):
        errors = check(skeleton, rate, plan_path, bvh_path)
        if errors:
            failed += 1
            print(f"{bvh_path}: FAILED\n  " + "\n  ".join(errors))
    print(f"{len(pairs) // 2 - failed} passed, {failed} failed")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
