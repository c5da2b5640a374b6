// The viewer's numbers, without three.js: the skeleton and its forward
// kinematics (docs/contract.md §2.1), the keyframe spline (§3 step 1), the
// closest point of an obstacle or limb to a point, and the divergence of a
// direction from a mobility ellipsoid's preferred axis or plane (§3 step 6).
// Plain arrays: vectors [x, y, z], quaternions [x, y, z, w], angles of a
// pose in degrees. The browser test checks these against the service: the
// spline against the answer's `frames`, forward kinematics against
// `POST /v1/mobility`'s positions, and the divergence against each
// candidate's `divergence_deg`.

// ---------------------------------------------------------------- vectors

export const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
export const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
export const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
export const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
export const norm = (a) => Math.hypot(a[0], a[1], a[2]);
export const dist = (a, b) => norm(sub(a, b));

export function normalize(a) {
  const n = norm(a);
  return n > 0 ? scale(a, 1 / n) : [0, 0, 0];
}

// ------------------------------------------------------------ quaternions

export const QUAT_IDENTITY = [0, 0, 0, 1];

export function quatMul(a, b) {
  const [ax, ay, az, aw] = a;
  const [bx, by, bz, bw] = b;
  return [
    aw * bx + ax * bw + ay * bz - az * by,
    aw * by - ax * bz + ay * bw + az * bx,
    aw * bz + ax * by - ay * bx + az * bw,
    aw * bw - ax * bx - ay * by - az * bz,
  ];
}

/** Rotation by `deg` degrees about the unit vector `axis`. */
export function quatAxisAngle(axis, deg) {
  const h = (deg * Math.PI) / 360;
  const s = Math.sin(h);
  return [axis[0] * s, axis[1] * s, axis[2] * s, Math.cos(h)];
}

export function quatNormalize(q) {
  const n = Math.hypot(q[0], q[1], q[2], q[3]);
  return n > 0 ? q.map((c) => c / n) : QUAT_IDENTITY.slice();
}

/** `q` applied to the vector `v`. */
export function rotate(q, v) {
  const u = [q[0], q[1], q[2]];
  const w = q[3];
  const t = scale(cross(u, v), 2);
  return add(add(v, scale(t, w)), cross(u, t));
}

export const conjugate = (q) => [-q[0], -q[1], -q[2], q[3]];

// --------------------------------------------------------------- skeleton

/**
 * The skeleton of a request (`GET /v1/skeletons/{name}` or the request's
 * own object) indexed for forward kinematics: joints in an order where
 * every parent comes before its children, DOF axes normalised, every DOF
 * numbered in declared order (the pose vector of the spline).
 */
export function buildSkeleton(spec) {
  if (!spec || !Array.isArray(spec.joints) || !Array.isArray(spec.limbs)) {
    throw new Error('a skeleton needs joints and limbs');
  }
  const index = new Map(spec.joints.map((j, i) => [j.name, i]));
  let dofCount = 0;
  const joints = spec.joints.map((j) => {
    const dofs = (j.dofs || []).map((d) => ({ name: d.name, axis: normalize(d.axis), min: d.min, max: d.max }));
    const joint = { name: j.name, parentName: j.parent, parent: -1, offset: j.offset, dofs, firstDof: dofCount };
    dofCount += dofs.length;
    return joint;
  });
  for (const j of joints) {
    if (j.parentName !== null && j.parentName !== undefined) {
      if (!index.has(j.parentName)) throw new Error(`joint ${j.name}: unknown parent ${j.parentName}`);
      j.parent = index.get(j.parentName);
    }
  }
  // Parents first (the service has checked the tree has one root, no cycle).
  const order = [];
  const placed = new Array(joints.length).fill(false);
  while (order.length < joints.length) {
    let progressed = false;
    joints.forEach((j, i) => {
      if (!placed[i] && (j.parent < 0 || placed[j.parent])) {
        placed[i] = true;
        order.push(i);
        progressed = true;
      }
    });
    if (!progressed) throw new Error('the skeleton has a cycle');
  }
  const limbs = spec.limbs.map((l) => {
    if (!index.has(l.joint)) throw new Error(`limb ${l.name}: unknown joint ${l.joint}`);
    return { name: l.name, joint: index.get(l.joint), start: l.start, end: l.end, radius: l.radius };
  });
  const limbIndex = new Map(limbs.map((l, i) => [l.name, i]));
  const arms = (spec.arms || []).map((a) => ({
    name: a.name,
    shoulder: index.get(a.shoulder),
    elbow: index.get(a.elbow),
    wrist: a.wrist ? index.get(a.wrist) : -1,
    upper: limbIndex.get(a.upper),
    lower: limbIndex.get(a.lower),
    hand: a.hand ? limbIndex.get(a.hand) : -1,
    jointNames: [a.shoulder, a.elbow].concat(a.wrist ? [a.wrist] : []),
  }));
  return { name: spec.name, joints, order, index, limbs, limbIndex, arms, dofCount };
}

/** A pose object (`{joint: [deg, ..]}`, missing joints at rest) as the DOF vector. */
export function poseVector(sk, pose) {
  const v = new Array(sk.dofCount).fill(0);
  for (const [name, angles] of Object.entries(pose || {})) {
    const j = sk.index.get(name);
    if (j === undefined) continue;
    const joint = sk.joints[j];
    joint.dofs.forEach((_, k) => {
      v[joint.firstDof + k] = Number(angles[k]) || 0;
    });
  }
  return v;
}

/** The DOF vector as a pose object listing every joint with DOFs. */
export function vectorPose(sk, v) {
  const pose = {};
  for (const j of sk.joints) {
    if (j.dofs.length) pose[j.name] = v.slice(j.firstDof, j.firstDof + j.dofs.length);
  }
  return pose;
}

/** `pose` with the joints of `overlay` replaced (a candidate's arm on the posture at TCol). */
export function overlayPose(pose, overlay) {
  return Object.assign({}, pose, overlay);
}

/**
 * World frame of every joint for the DOF vector `q`:
 * T_j = T_parent · Translate(offset) · Rot(axis₁, q₁) · Rot(axis₂, q₂) · …
 */
export function forward(sk, q) {
  const frames = new Array(sk.joints.length);
  for (const j of sk.order) {
    const joint = sk.joints[j];
    const parent = joint.parent >= 0 ? frames[joint.parent] : { p: [0, 0, 0], q: QUAT_IDENTITY };
    let rot = parent.q;
    joint.dofs.forEach((d, k) => {
      rot = quatMul(rot, quatAxisAngle(d.axis, q[joint.firstDof + k]));
    });
    frames[j] = { p: add(parent.p, rotate(parent.q, joint.offset)), q: rot };
  }
  return frames;
}

/** A point given in joint `j`'s frame, in the world. */
export function worldPoint(frames, j, local) {
  return add(frames[j].p, rotate(frames[j].q, local));
}

/** Every limb's world segment and radius. */
export function limbSegments(sk, frames) {
  return sk.limbs.map((l) => ({
    name: l.name,
    a: worldPoint(frames, l.joint, l.start),
    b: worldPoint(frames, l.joint, l.end),
    radius: l.radius,
  }));
}

/** The arm's shoulder, elbow, wrist (or forearm end) and hand point, world frame. */
export function armPoints(sk, frames, arm) {
  const lower = sk.limbs[arm.lower];
  const shoulder = frames[arm.shoulder].p;
  const elbow = frames[arm.elbow].p;
  const wrist = arm.wrist >= 0 ? frames[arm.wrist].p : worldPoint(frames, lower.joint, lower.end);
  return { shoulder, elbow, wrist, hand: handPoint(sk, frames, arm) };
}

/** The hand point: the distal end of the hand limb, or of the forearm without a hand (§2.1). */
export function handPoint(sk, frames, arm) {
  const l = sk.limbs[arm.hand >= 0 ? arm.hand : arm.lower];
  return worldPoint(frames, l.joint, l.end);
}

/** The task point of a correction: `hand` or `elbow` (the elbow joint's origin). */
export function taskPoint(sk, frames, arm, task) {
  return task === 'elbow' ? frames[arm.elbow].p : handPoint(sk, frames, arm);
}

// ----------------------------------------------------------------- spline

/**
 * The C2 cubic spline through `values[k]` (vectors) at `times[k]`, per
 * component, clamped to zero velocity at the first and last knot: the
 * interpolation of docs/contract.md §3 step 1. Returns `at(t)` (clamped to
 * the span).
 */
export function makeSpline(times, values) {
  const n = times.length;
  if (n < 2 || values.length !== n) throw new Error('a spline needs two knots or more');
  const dims = values[0].length;
  const h = [];
  for (let k = 0; k + 1 < n; k++) h.push(times[k + 1] - times[k]);
  // Knot slopes s[k][d]: zero at both ends; inside, the C2 conditions
  // h[k] s[k-1] + 2 (h[k-1] + h[k]) s[k] + h[k-1] s[k+1] = 3 (h[k] Δ[k-1] + h[k-1] Δ[k]),
  // a tridiagonal system solved by elimination.
  const slopes = Array.from({ length: n }, () => new Array(dims).fill(0));
  for (let d = 0; d < dims; d++) {
    const delta = (k) => (values[k + 1][d] - values[k][d]) / h[k];
    const m = n - 2; // unknowns s[1..n-2]
    if (m <= 0) continue;
    const diag = new Array(m);
    const rhs = new Array(m);
    for (let i = 0; i < m; i++) {
      const k = i + 1;
      diag[i] = 2 * (h[k - 1] + h[k]);
      rhs[i] = 3 * (h[k] * delta(k - 1) + h[k - 1] * delta(k));
    }
    // Sub-diagonal of row i is h[i+1] (coefficient of s[k-1]), super-diagonal h[i] (of s[k+1]).
    for (let i = 1; i < m; i++) {
      const w = h[i + 1] / diag[i - 1];
      diag[i] -= w * h[i - 1];
      rhs[i] -= w * rhs[i - 1];
    }
    const s = new Array(m);
    s[m - 1] = rhs[m - 1] / diag[m - 1];
    for (let i = m - 2; i >= 0; i--) s[i] = (rhs[i] - h[i] * s[i + 1]) / diag[i];
    for (let i = 0; i < m; i++) slopes[i + 1][d] = s[i];
  }
  const t0 = times[0];
  const t1 = times[n - 1];
  function at(t) {
    if (!(t > t0)) return values[0].slice();
    if (t >= t1) return values[n - 1].slice();
    let k = 0;
    let hi = n - 1;
    while (hi - k > 1) {
      const mid = (k + hi) >> 1;
      if (times[mid] <= t) k = mid;
      else hi = mid;
    }
    const hk = h[k];
    const u = (t - times[k]) / hk;
    // Cubic Hermite basis on [0, 1].
    const h00 = (1 + 2 * u) * (1 - u) * (1 - u);
    const h10 = u * (1 - u) * (1 - u);
    const h01 = u * u * (3 - 2 * u);
    const h11 = u * u * (u - 1);
    const out = new Array(dims);
    for (let d = 0; d < dims; d++) {
      out[d] = h00 * values[k][d] + h10 * hk * slopes[k][d] + h01 * values[k + 1][d] + h11 * hk * slopes[k + 1][d];
    }
    return out;
  }
  return { at, span: [t0, t1] };
}

/** The spline of a list of keyframes (`{time, pose}`) over the skeleton's DOF vector. */
export function keyframeSpline(sk, keyframes) {
  return makeSpline(
    keyframes.map((k) => k.time),
    keyframes.map((k) => poseVector(sk, k.pose)),
  );
}

// --------------------------------------------------------- closest points

function clamp(x, lo, hi) {
  return Math.min(hi, Math.max(lo, x));
}

/** The point of segment ab closest to p. */
export function closestOnSegment(p, a, b) {
  const ab = sub(b, a);
  const l2 = dot(ab, ab);
  const t = l2 > 0 ? clamp(dot(sub(p, a), ab) / l2, 0, 1) : 0;
  return add(a, scale(ab, t));
}

/** The point of triangle abc closest to p (Ericson, Real-Time Collision Detection, 5.1.5). */
export function closestOnTriangle(p, a, b, c) {
  const ab = sub(b, a);
  const ac = sub(c, a);
  const ap = sub(p, a);
  const d1 = dot(ab, ap);
  const d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const bp = sub(p, b);
  const d3 = dot(ab, bp);
  const d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return add(a, scale(ab, d1 / (d1 - d3)));
  const cp = sub(p, c);
  const d5 = dot(ab, cp);
  const d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return add(a, scale(ac, d2 / (d2 - d6)));
  const va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
    return add(b, scale(sub(c, b), (d4 - d3) / (d4 - d3 + (d5 - d6))));
  }
  const denom = 1 / (va + vb + vc);
  return add(a, add(scale(ab, vb * denom), scale(ac, vc * denom)));
}

/**
 * The point of an obstacle (request format) closest to the world point p;
 * p itself when inside, as the service measures it. `triangles` (local
 * frame, [[a, b, c], ..]) is the hull of a `convex` obstacle or the
 * triangles of a `mesh`; a mesh counts its surface only.
 */
export function closestOnObstacle(obstacle, p, triangles) {
  const pos = obstacle.position;
  const q = quatNormalize(obstacle.rotation || QUAT_IDENTITY);
  const l = rotate(conjugate(q), sub(p, pos));
  const s = obstacle.shape;
  let c;
  switch (s.type) {
    case 'sphere': {
      const n = norm(l);
      c = n <= s.radius ? l : scale(l, s.radius / n);
      break;
    }
    case 'box': {
      const e = s.half_extents;
      c = [clamp(l[0], -e[0], e[0]), clamp(l[1], -e[1], e[1]), clamp(l[2], -e[2], e[2])];
      break;
    }
    case 'cylinder': {
      const radial = Math.hypot(l[0], l[2]);
      const f = radial > s.radius ? s.radius / radial : 1;
      c = [l[0] * f, clamp(l[1], -s.half_height, s.half_height), l[2] * f];
      break;
    }
    case 'capsule': {
      const axis = [0, clamp(l[1], -s.half_height, s.half_height), 0];
      const off = sub(l, axis);
      const n = norm(off);
      c = n <= s.radius ? l : add(axis, scale(off, s.radius / n));
      break;
    }
    case 'convex':
    case 'mesh': {
      let best = null;
      let bestD = Infinity;
      let inside = s.type === 'convex';
      for (const [a, b, cc] of triangles || []) {
        const x = closestOnTriangle(l, a, b, cc);
        const d = dist(x, l);
        if (d < bestD) {
          bestD = d;
          best = x;
        }
        // Outward faces (the hull is wound counter-clockwise seen from outside).
        if (inside && dot(cross(sub(b, a), sub(cc, a)), sub(l, a)) > 0) inside = false;
      }
      c = inside || !best ? l : best;
      break;
    }
    default:
      throw new Error(`unknown obstacle shape ${s.type}`);
  }
  return add(pos, rotate(q, c));
}

/** The point of a capsule (segment ab, radius r) closest to p; p when inside. */
export function closestOnCapsule(p, a, b, r) {
  const axis = closestOnSegment(p, a, b);
  const off = sub(p, axis);
  const n = norm(off);
  return n <= r ? p : add(axis, scale(off, r / n));
}

// ------------------------------------------------------------- divergence

/**
 * The angle in degrees between the direction d and a mobility answer's
 * preferred set: its axis v₁ (a line), its plane (v₁, v₂), or 0 for a
 * sphere — §3 step 6.
 */
export function divergenceDeg(mobility, d) {
  const n = norm(d);
  if (!(n > 0)) return 90;
  const u = scale(d, 1 / n);
  const deg = (r) => (r * 180) / Math.PI;
  switch (mobility.ellipsoid) {
    case 'sphere':
      return 0;
    case 'axis':
      return deg(Math.acos(Math.min(1, Math.abs(dot(u, mobility.eigenvectors[0])))));
    case 'plane':
      return deg(Math.asin(Math.min(1, Math.abs(dot(u, mobility.eigenvectors[2])))));
    default:
      throw new Error(`unknown ellipsoid ${mobility.ellipsoid}`);
  }
}

// ---------------------------------------------------------------- colours

/** Colours of discarded candidates, by status. */
export const STATUS_COLOURS = {
  collides: '#ff40ff',
  joint_limit: '#8c6bff',
  too_far: '#8a8a8a',
  path_collides: '#00e5ff',
};

/** A valid candidate's colour: green at 0°, yellow at 45°, red at 90° of divergence. */
export function divergenceColour(deg) {
  const f = clamp(deg / 90, 0, 1);
  const hue = 120 * (1 - f);
  return `hsl(${hue.toFixed(1)}, 90%, 50%)`;
}

export function candidateColour(c) {
  return c.status === 'valid' ? divergenceColour(c.divergence_deg) : STATUS_COLOURS[c.status] || '#ffffff';
}
