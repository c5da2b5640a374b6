// The 3D view (three.js): the figure as limb capsules, the obstacles, the
// original motion as a translucent figure, the candidate ghosts of a
// correction, the focused candidate's arm, the mobility ellipsoid with its
// preferred axis (or plane) and the segment from the task point to the
// obstacle. World frame as the contract's: +Y up, the figure faces +Z.

import * as THREE from 'three';
import { OrbitControls } from '/viewer/assets/vendor/three/examples/jsm/controls/OrbitControls.js';
import { ConvexHull } from '/viewer/assets/vendor/three/examples/jsm/math/ConvexHull.js';
import * as M from './model.js';

export const COLOURS = {
  background: 0x1e2228,
  figure: 0xe0b48a,
  original: 0xcfd8dc,
  obstacle: 0x2f6fd0,
  focus: 0xffffff,
  axis: 0xffea00,
  segment: 0xffffff,
  ellipsoid: 0x7fffd4,
};

const v3 = (p) => new THREE.Vector3(p[0], p[1], p[2]);
const UP = new THREE.Vector3(0, 1, 0);

/** Places a Y-axis unit-length mesh (capsule, cylinder) on segment ab. */
function placeOnSegment(mesh, a, b) {
  const A = v3(a);
  const d = v3(b).sub(A);
  const len = d.length();
  mesh.position.copy(A).addScaledVector(d, 0.5);
  if (len > 1e-12) mesh.quaternion.setFromUnitVectors(UP, d.divideScalar(len));
}

/** A figure: one capsule per limb, placed by `update(segments)`. */
class Figure {
  constructor(sk, material, kind) {
    this.group = new THREE.Group();
    this.meshes = sk.limbs.map((l) => {
      const len = M.dist(l.start, l.end);
      const geom = len > 1e-9 ? new THREE.CapsuleGeometry(l.radius, len, 6, 16) : new THREE.SphereGeometry(l.radius, 16, 12);
      const mesh = new THREE.Mesh(geom, material);
      mesh.name = l.name;
      mesh.userData.kind = kind;
      this.group.add(mesh);
      return mesh;
    });
  }

  update(segments) {
    segments.forEach((s, i) => placeOnSegment(this.meshes[i], s.a, s.b));
  }

  dispose() {
    this.meshes.forEach((m) => m.geometry.dispose());
  }
}

/**
 * Outward-wound triangles (local frame) of a convex or mesh obstacle, for
 * drawing and for the closest point of model.js.
 */
export function obstacleTriangles(shape) {
  if (shape.type === 'mesh') {
    return shape.indices.map((t) => t.map((i) => shape.vertices[i]));
  }
  if (shape.type !== 'convex') return null;
  const hull = new ConvexHull().setFromPoints(shape.points.map(v3));
  const centre = shape.points.reduce((c, p) => M.add(c, M.scale(p, 1 / shape.points.length)), [0, 0, 0]);
  const tris = [];
  for (const face of hull.faces) {
    const loop = [];
    let e = face.edge;
    do {
      loop.push(e.head().point.toArray());
      e = e.next;
    } while (e !== face.edge);
    for (let k = 1; k + 1 < loop.length; k++) {
      let t = [loop[0], loop[k], loop[k + 1]];
      const n = M.cross(M.sub(t[1], t[0]), M.sub(t[2], t[0]));
      if (M.dot(n, M.sub(centre, t[0])) > 0) t = [t[0], t[2], t[1]];
      tris.push(t);
    }
  }
  return tris;
}

function obstacleGeometry(shape, triangles) {
  switch (shape.type) {
    case 'sphere':
      return new THREE.SphereGeometry(shape.radius, 32, 24);
    case 'box': {
      const e = shape.half_extents;
      return new THREE.BoxGeometry(2 * e[0], 2 * e[1], 2 * e[2]);
    }
    case 'cylinder':
      return new THREE.CylinderGeometry(shape.radius, shape.radius, 2 * shape.half_height, 32);
    case 'capsule':
      return new THREE.CapsuleGeometry(shape.radius, 2 * shape.half_height, 8, 24);
    case 'convex':
    case 'mesh': {
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.Float32BufferAttribute(triangles.flat(2), 3));
      g.computeVertexNormals();
      return g;
    }
    default:
      throw new Error(`unknown obstacle shape ${shape.type}`);
  }
}

export class View {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(1);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(COLOURS.background);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
    this.camera.position.set(-1.4, 1.6, 2.4);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.target.set(0, 1.1, 0.2);
    this.controls.addEventListener('change', () => this.requestRender());
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(-2, 4, 3);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(4, 40, 0x555b66, 0x343a42);
    this.scene.add(grid);
    this.world = new THREE.Group();
    this.scene.add(this.world);
    this.materials = {
      figure: new THREE.MeshStandardMaterial({ color: COLOURS.figure, roughness: 0.7 }),
      original: new THREE.MeshStandardMaterial({
        color: COLOURS.original,
        transparent: true,
        opacity: 0.3,
        depthWrite: false,
      }),
      obstacle: new THREE.MeshStandardMaterial({ color: COLOURS.obstacle, roughness: 0.5, side: THREE.DoubleSide }),
      focus: new THREE.MeshStandardMaterial({ color: COLOURS.focus, transparent: true, opacity: 0.55 }),
      ellipsoid: new THREE.MeshStandardMaterial({
        color: COLOURS.ellipsoid,
        transparent: true,
        opacity: 0.35,
        depthWrite: false,
        side: THREE.DoubleSide,
      }),
    };
    this.figure = null;
    this.original = null;
    this.ghosts = null;
    this.ghostPoints = [];
    this.focus = null;
    this.overlay = null;
    this.dirty = true;
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
    const loop = () => {
      if (this.dirty) {
        this.dirty = false;
        this.renderer.render(this.scene, this.camera);
        this.frameCount = (this.frameCount || 0) + 1;
      }
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  requestRender() {
    this.dirty = true;
  }

  resize() {
    const w = this.canvas.clientWidth || 800;
    const h = this.canvas.clientHeight || 600;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  /** Removes everything of the previous scene. */
  clear() {
    for (const f of [this.figure, this.original]) f?.dispose();
    this.world.traverse((o) => {
      if (o.geometry && !o.userData.shared) o.geometry.dispose();
    });
    this.world.clear();
    this.figure = this.original = this.ghosts = this.focus = this.overlay = null;
    this.ghostPoints = [];
    this.requestRender();
  }

  /** A new scene: the skeleton's two figures and the obstacles. */
  setScene(sk, obstacles, triangles) {
    this.clear();
    this.figure = new Figure(sk, this.materials.figure, 'figure');
    this.original = new Figure(sk, this.materials.original, 'original');
    this.world.add(this.figure.group, this.original.group);
    for (const [i, o] of obstacles.entries()) {
      const mesh = new THREE.Mesh(obstacleGeometry(o.shape, triangles[i]), this.materials.obstacle);
      mesh.name = o.id;
      mesh.userData.kind = 'obstacle';
      mesh.position.copy(v3(o.position));
      const q = M.quatNormalize(o.rotation || M.QUAT_IDENTITY);
      mesh.quaternion.set(q[0], q[1], q[2], q[3]);
      this.world.add(mesh);
    }
    this.requestRender();
  }

  /** Poses the figures (segments of model.limbSegments); null hides one. */
  pose(corrected, original) {
    this.figure.group.visible = !!corrected;
    this.original.group.visible = !!original;
    if (corrected) this.figure.update(corrected);
    if (original) this.original.update(original);
    this.requestRender();
  }

  /**
   * Frames the camera on a box [min, max]. Of three views — from the front
   * on the side of `side` (-1 the figure's right, +1 its left), from that
   * side, from the front — the first that neither looks along the
   * obstacle's `axis` (a cylinder's) nor puts the obstacle at `obstacle`
   * in front of the body's centre `body` (within 0.15 m across the
   * screen); failing that, the one that best separates them.
   */
  frame(min, max, side, { axis, obstacle, body } = {}) {
    const c = v3(M.scale(M.add(min, max), 0.5));
    const r = Math.max(0.3, M.dist(min, max) / 2);
    const views = [
      new THREE.Vector3(0.6 * side, 0.35, 1),
      new THREE.Vector3(side, 0.35, 0.45),
      new THREE.Vector3(0, 0.3, 1),
    ].map((v) => v.normalize());
    const along = (v) => (axis ? Math.abs(v.dot(v3(axis))) : 0);
    const apart = (v) => {
      if (!obstacle || !body) return Infinity;
      const across = new THREE.Vector3().crossVectors(v, UP).normalize();
      return Math.abs(v3(obstacle).sub(v3(body)).dot(across));
    };
    const usable = views.filter((v) => along(v) < 0.6);
    const pool = usable.length ? usable : views;
    const dir = pool.find((v) => apart(v) >= 0.15) || pool.reduce((a, b) => (apart(b) > apart(a) ? b : a));
    const fov = THREE.MathUtils.degToRad(this.camera.fov / 2);
    // The bounding sphere of the box fits the narrower of the two fields of view.
    const d = r / Math.sin(Math.min(fov, Math.atan(Math.tan(fov) * this.camera.aspect)));
    this.controls.target.copy(c);
    this.camera.position.copy(c).addScaledVector(dir, d);
    this.camera.lookAt(c);
    this.controls.update();
    this.requestRender();
  }

  /** Keeps the view's direction and brings the camera to `radius` metres around `p`. */
  closeUp(p, radius) {
    const dir = this.camera.position.clone().sub(this.controls.target).normalize();
    const fov = THREE.MathUtils.degToRad(this.camera.fov / 2);
    const d = radius / Math.sin(Math.min(fov, Math.atan(Math.tan(fov) * this.camera.aspect)));
    this.controls.target.copy(v3(p));
    this.camera.position.copy(v3(p)).addScaledVector(dir, d);
    this.controls.update();
    this.requestRender();
  }

  /**
   * The candidate ghosts: per candidate, the polyline shoulder → elbow →
   * wrist → hand point and a dot at its task point, each in its colour.
   */
  setGhosts(ghosts) {
    if (this.ghosts) {
      this.world.remove(this.ghosts);
      this.ghosts.traverse((o) => o.geometry?.dispose());
    }
    this.ghosts = new THREE.Group();
    this.ghostPoints = ghosts.map((g) => ({ index: g.index, task: g.task }));
    const lines = [];
    const lineColours = [];
    const dots = [];
    const dotColours = [];
    const colour = new THREE.Color();
    for (const g of ghosts) {
      colour.setStyle(g.colour);
      const chain = [g.points.shoulder, g.points.elbow, g.points.wrist, g.points.hand];
      for (let k = 0; k + 1 < chain.length; k++) {
        lines.push(...chain[k], ...chain[k + 1]);
        lineColours.push(colour.r, colour.g, colour.b, colour.r, colour.g, colour.b);
      }
      dots.push(...g.task);
      dotColours.push(colour.r, colour.g, colour.b);
    }
    const lg = new THREE.BufferGeometry();
    lg.setAttribute('position', new THREE.Float32BufferAttribute(lines, 3));
    lg.setAttribute('color', new THREE.Float32BufferAttribute(lineColours, 3));
    const lm = new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.22, depthWrite: false });
    const dg = new THREE.BufferGeometry();
    dg.setAttribute('position', new THREE.Float32BufferAttribute(dots, 3));
    dg.setAttribute('color', new THREE.Float32BufferAttribute(dotColours, 3));
    const dm = new THREE.PointsMaterial({ vertexColors: true, size: 4, sizeAttenuation: false });
    this.ghosts.add(new THREE.LineSegments(lg, lm), new THREE.Points(dg, dm));
    this.world.add(this.ghosts);
    this.requestRender();
  }

  showGhosts(visible) {
    if (this.ghosts) this.ghosts.visible = visible;
    this.requestRender();
  }

  /** The focused candidate's arm as capsules (segments of its arm's limbs), or none. */
  setFocus(segments) {
    if (this.focus) {
      this.world.remove(this.focus);
      this.focus.traverse((o) => o.geometry?.dispose());
      this.focus = null;
    }
    if (segments) {
      this.focus = new THREE.Group();
      for (const s of segments) {
        const len = M.dist(s.a, s.b);
        const mesh = new THREE.Mesh(new THREE.CapsuleGeometry(s.radius * 1.02, len, 6, 16), this.materials.focus);
        placeOnSegment(mesh, s.a, s.b);
        mesh.userData.kind = 'focus';
        this.focus.add(mesh);
      }
      this.world.add(this.focus);
    }
    this.requestRender();
  }

  /**
   * The quantities of the paper's figures 1–3 at a via point: the mobility
   * ellipsoid at the task point E (semi-axes along the eigenvectors,
   * proportional to the eigenvalues, the largest drawn `size` metres), the
   * preferred axis v₁ (or the preferred plane), and the segment from E to
   * the closest point of the obstacle.
   */
  setMobility(m) {
    if (this.overlay) {
      this.world.remove(this.overlay);
      this.overlay.traverse((o) => o.geometry?.dispose());
      this.overlay = null;
    }
    if (!m) {
      this.requestRender();
      return;
    }
    const g = new THREE.Group();
    const E = v3(m.point);
    const size = 0.12;
    const lmax = Math.max(...m.eigenvalues);
    const [e1, e2] = m.eigenvectors.map(v3);
    const e3 = new THREE.Vector3().crossVectors(e1, e2);
    const ell = new THREE.Mesh(new THREE.SphereGeometry(1, 32, 16), this.materials.ellipsoid);
    ell.position.copy(E);
    ell.quaternion.setFromRotationMatrix(new THREE.Matrix4().makeBasis(e1, e2, e3));
    ell.scale.set(...m.eigenvalues.map((l) => Math.max(0.004, (size * l) / lmax)));
    g.add(ell);
    const line = (a, b, colour) => {
      const geom = new THREE.BufferGeometry().setFromPoints([a, b]);
      return new THREE.Line(geom, new THREE.LineBasicMaterial({ color: colour, depthTest: false }));
    };
    if (m.ellipsoid === 'plane') {
      const disc = new THREE.Mesh(
        new THREE.CircleGeometry(0.15, 48),
        new THREE.MeshBasicMaterial({ color: COLOURS.axis, transparent: true, opacity: 0.25, side: THREE.DoubleSide }),
      );
      disc.position.copy(E);
      disc.quaternion.setFromUnitVectors(new THREE.Vector3(0, 0, 1), e3.clone().normalize());
      g.add(disc);
    } else if (m.ellipsoid === 'axis') {
      g.add(line(E.clone().addScaledVector(e1, -0.15), E.clone().addScaledVector(e1, 0.15), COLOURS.axis));
    }
    const C = v3(m.closest);
    g.add(line(E, C, COLOURS.segment));
    const dot = new THREE.Mesh(new THREE.SphereGeometry(0.006, 12, 8), new THREE.MeshBasicMaterial({ color: COLOURS.segment }));
    dot.position.copy(C);
    g.add(dot);
    g.renderOrder = 10;
    g.traverse((o) => {
      o.userData.kind = 'overlay';
    });
    this.overlay = g;
    this.world.add(g);
    this.requestRender();
  }

  /** A world point in CSS pixels of the canvas (x right, y down), and whether it is in front of the camera. */
  project(p) {
    const v = v3(p).project(this.camera);
    const rect = this.canvas.getBoundingClientRect();
    return { x: ((v.x + 1) / 2) * rect.width, y: ((1 - v.y) / 2) * rect.height, visible: v.z < 1 && v.z > -1 };
  }

  /**
   * The first surface drawn at (x, y) on the canvas, opaque or not:
   * `{kind, name}` with kind `figure`, `original`, `obstacle`, `focus` or
   * `overlay`, or null. Ghost lines and dots are not surfaces.
   */
  hitAt(x, y) {
    const rect = this.canvas.getBoundingClientRect();
    const ndc = new THREE.Vector2((x / rect.width) * 2 - 1, 1 - (y / rect.height) * 2);
    const ray = new THREE.Raycaster();
    ray.setFromCamera(ndc, this.camera);
    const meshes = [];
    this.world.traverseVisible((o) => o.isMesh && meshes.push(o));
    const hit = ray.intersectObjects(meshes, false)[0];
    return hit ? { kind: hit.object.userData.kind, name: hit.object.name } : null;
  }

  /**
   * The drawn ghost whose task point is nearest the click ray through
   * (x, y) on the canvas — by the angle between the ray and the direction
   * to the point, so a dot is picked where it is seen whatever its depth —
   * within `radius` pixels' worth of angle; of points the ray passes
   * equally near, the one nearer the camera. -1 if none.
   */
  pick(x, y, radius = 10) {
    if (!this.ghosts || !this.ghosts.visible) return -1;
    const rect = this.canvas.getBoundingClientRect();
    const ray = new THREE.Raycaster();
    ray.setFromCamera(new THREE.Vector2((x / rect.width) * 2 - 1, 1 - (y / rect.height) * 2), this.camera);
    const { origin, direction } = ray.ray;
    // The angle one pixel spans at the centre of the view.
    const perPixel = THREE.MathUtils.degToRad(this.camera.fov) / rect.height;
    let best = -1;
    let bestAngle = radius * perPixel;
    let bestDepth = Infinity;
    const to = new THREE.Vector3();
    for (const g of this.ghostPoints) {
      to.set(g.task[0], g.task[1], g.task[2]).sub(origin);
      const depth = to.dot(direction);
      if (depth <= 0) continue;
      const angle = to.angleTo(direction);
      if (angle < bestAngle - 1e-9 || (Math.abs(angle - bestAngle) <= 1e-9 && depth < bestDepth)) {
        best = g.index;
        bestAngle = angle;
        bestDepth = depth;
      }
    }
    return best;
  }
}
