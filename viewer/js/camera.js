// Where the camera goes: on the action of a new answer, on an opened
// glTF, and close up to the focused candidate's task point.

import * as M from './model.js';
import { state, view } from './page.js';

/**
 * The camera on where the action is: the arms over the corrected motion,
 * the joints they hang from, and the obstacles; seen from the front, on
 * the side of the first corrected (or unresolved) arm.
 */
export function frameCamera(answer, obstacles) {
  const sk = state.sk;
  const pts = [];
  const named = new Set(answer.corrections.concat(answer.unresolved).map((c) => c.arm));
  const arms = sk.arms.filter((a) => named.has(a.name));
  const armLimbs = new Set((arms.length ? arms : sk.arms).flatMap((a) => [a.upper, a.lower, a.hand]));
  for (let k = 0; k <= 12; k++) {
    const t = state.span[0] + ((state.span[1] - state.span[0]) * k) / 12;
    const frames = M.forward(sk, state.corrected.at(t));
    const segs = M.limbSegments(sk, frames);
    segs.forEach((s, i) => armLimbs.has(i) && pts.push(s.a, s.b));
    for (const a of sk.arms) {
      const parent = sk.joints[a.shoulder].parent;
      if (parent >= 0) pts.push(frames[parent].p);
    }
  }
  if (!pts.length) pts.push(...M.limbSegments(sk, M.forward(sk, state.corrected.at(state.span[0]))).flatMap((s) => [s.a, s.b]));
  for (const o of obstacles) {
    const r = obstacleRadius(o.shape);
    for (const d of [[r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0], [0, 0, r], [0, 0, -r]]) pts.push(M.add(o.position, d));
  }
  const min = [0, 1, 2].map((i) => Math.min(...pts.map((p) => p[i])));
  const max = [0, 1, 2].map((i) => Math.max(...pts.map((p) => p[i])));
  const first = answer.corrections[0] || answer.unresolved[0];
  const target = first && obstacles.find((o) => o.id === first.obstacle);
  const axis =
    target && ['cylinder', 'capsule'].includes(target.shape.type)
      ? M.rotate(M.quatNormalize(target.rotation || M.QUAT_IDENTITY), [0, 1, 0])
      : null;
  // The body's centre: the middle of the joints the arms hang from, at the start.
  const f0 = M.forward(sk, state.corrected.at(state.span[0]));
  const hangs = sk.arms.map((a) => sk.joints[a.shoulder].parent).filter((j) => j >= 0);
  const body = hangs.length ? f0[hangs[0]].p : null;
  view.frame(min, max, first && first.arm === 'left' ? 1 : -1, { axis, obstacle: target && target.position, body });
}

/** A radius that bounds the obstacle about its position. */
function obstacleRadius(shape) {
  switch (shape.type) {
    case 'sphere':
      return shape.radius;
    case 'box':
      return M.norm(shape.half_extents);
    case 'cylinder':
    case 'capsule':
      return Math.hypot(shape.radius, shape.half_height) + (shape.type === 'capsule' ? shape.radius : 0);
    case 'convex':
      return Math.max(...shape.points.map(M.norm));
    case 'mesh':
      return Math.max(...shape.vertices.map(M.norm));
    default:
      return 0;
  }
}

/** The camera on an opened glTF (gltf.js), from the front (+Z, where the figure faces). */
export function frameGltf(gltf) {
  const box = gltf.bounds();
  if (box) view.frame(box.min, box.max, -1);
}

/** The camera close up to the focused candidate's task point, once its mobility is shown. */
export function closeUp() {
  if (state.mobilityPoint) view.closeUp(state.mobilityPoint, 0.3);
}
