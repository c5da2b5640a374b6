// The viewer's page: feeds a request to POST /v1/plan (an example, a pasted
// or dropped request), draws the answer, plays the original and corrected
// motion, lists corrections, unresolved collisions and warnings, shows the
// candidates of a correction as ghosts with their diagnostics, and asks
// POST /v1/mobility for the ellipsoid of the focused candidate.

import * as M from './model.js';
import { View, obstacleTriangles } from './scene.js';
import { Timeline } from './timeline.js';
import { loadGltf } from './gltf.js';
import { candidateLines, defaultGhosts, fmt, legend, li, listAnswer } from './panel.js';

const $ = (id) => document.getElementById(id);

/** Angles, positions and divergences the viewer recomputes must agree with the service's to these. */
const TOLERANCE = { splineDeg: 1e-6, fkMetres: 1e-9, divergenceDeg: 1e-6 };

const state = {
  request: null,
  answer: null,
  spec: null,
  sk: null,
  triangles: [],
  corrected: null,
  original: null,
  span: [0, 1],
  t: 0,
  playing: false,
  speed: 1,
  motion: 'both',
  correction: -1,
  candidate: -1,
  basePose: null,
  ghosts: [],
  shownGhosts: [],
  checks: {},
  generation: 0,
  mobilityGeneration: 0,
  pending: 0,
  gltf: null,
  mobilityPoint: null,
};

const view = (() => {
  try {
    return new View($('view'));
  } catch (err) {
    // No WebGL (disabled, or no GPU and no software fallback): say so on the page.
    $('error').hidden = false;
    $('error').textContent = `This browser cannot draw the 3D view (WebGL): ${err.message}`;
    document.body.dataset.state = 'error';
    throw err;
  }
})();
const timeline = new Timeline($('timeline'), (t) => setTime(t));

// ------------------------------------------------------------------ calls

class Problem extends Error {
  constructor(status, problem, text) {
    super((problem && problem.detail) || text || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

function headers(json) {
  const h = {};
  if (json) h['content-type'] = 'application/json';
  const token = $('token').value.trim();
  if (token) h.authorization = `Bearer ${token}`;
  return h;
}

async function call(path, body) {
  const init = body === undefined ? { headers: headers(false) } : { method: 'POST', headers: headers(true), body: JSON.stringify(body) };
  const res = await fetch(path, init);
  const text = await res.text();
  let data = null;
  try {
    data = JSON.parse(text);
  } catch {
    data = null;
  }
  if (!res.ok) throw new Problem(res.status, data, text);
  return data;
}

// ------------------------------------------------------------ page state

function busy(on) {
  state.pending += on ? 1 : -1;
  if (state.pending === 0 && document.body.dataset.state === 'loading') document.body.dataset.state = 'ready';
  if (on) {
    document.body.dataset.state = 'loading';
    delete document.body.dataset.drawn;
  } else if (state.pending === 0) signalDrawn();
}

/**
 * Once nothing is pending and the view has rendered since (two animation
 * frames: the renderer draws on the first), `body[data-drawn]` holds a
 * count of the scenes drawn and a `viapoint:drawn` event is sent: tests
 * and screenshots wait for it, not for time. An error is drawn too (the
 * page says what went wrong).
 */
let drawnCount = 0;
function signalDrawn() {
  view.requestRender();
  requestAnimationFrame(() =>
    requestAnimationFrame(() => {
      if (state.pending !== 0 || document.body.dataset.state === 'loading') return;
      drawnCount += 1;
      document.body.dataset.drawn = String(drawnCount);
      window.dispatchEvent(new CustomEvent('viapoint:drawn', { detail: { count: drawnCount, state: document.body.dataset.state } }));
    }),
  );
}

/** The hint over the empty 3D view: shown while there is neither an answer nor a glTF. */
function showHint() {
  $('hint').hidden = !!(state.answer || state.gltf);
}

function showError(err) {
  const box = $('error');
  box.hidden = false;
  box.textContent = '';
  if (err instanceof Problem) {
    const p = err.problem || {};
    let text = `${err.status} ${p.title || ''}\n${err.message}`;
    for (const e of p.errors || []) {
      if (e.path && !err.message.includes(e.path)) text += `\n• ${e.path}: ${e.reason}`;
    }
    if (err.status === 401) text += '\nThis service needs an API token: enter it above and load again.';
    box.textContent = text;
    box.dataset.status = String(err.status);
  } else {
    // Not the service's answer: a fault of the page or of the request text.
    box.textContent = String(err.message || err);
    box.dataset.status = 'client';
    if (!(err instanceof SyntaxError) && !err.userFacing) console.error(err);
  }
  document.body.dataset.state = 'error';
}

function clearError() {
  $('error').hidden = true;
  $('error').textContent = '';
}

function setStatus(text) {
  $('status').textContent = text;
}

// --------------------------------------------------------------- feeding

function userError(message) {
  const e = new Error(message);
  e.userFacing = true;
  return e;
}

/** Plans `request` and shows the answer; `example` names a built-in one. */
async function planRequest(request, example) {
  const generation = ++state.generation;
  clearError();
  if (request === null || typeof request !== 'object' || Array.isArray(request)) {
    showError(userError('A plan request is a JSON object: {"keyframes": [...], "obstacles": [...]}.'));
    return;
  }
  $('request').value = JSON.stringify(request, null, 2);
  $('share').href = example ? `/viewer?example=${encodeURIComponent(example)}` : '/viewer';
  $('share').hidden = !example;
  if (example) history.replaceState(null, '', `/viewer?example=${encodeURIComponent(example)}`);
  else history.replaceState(null, '', '/viewer');
  setStatus('planning…');
  busy(true);
  try {
    // The frames of the answer are the service's own samples of the final
    // spline: the viewer checks its spline against them.
    const body = structuredClone(request);
    body.options = Object.assign({}, body.options);
    if (body.options.include_frames === undefined) body.options.include_frames = true;
    const skeleton = request.skeleton === undefined ? 'adult-50th' : request.skeleton;
    const specCall =
      typeof skeleton === 'string'
        ? call(`/v1/skeletons/${encodeURIComponent(skeleton)}`)
        : Promise.resolve(skeleton);
    const [plan, spec] = await Promise.allSettled([call('/v1/plan', body), specCall]);
    if (generation !== state.generation) return;
    if (plan.status === 'rejected') throw plan.reason;
    if (spec.status === 'rejected') throw spec.reason;
    show(request, plan.value, spec.value);
  } catch (err) {
    if (generation === state.generation) {
      showError(err);
      setStatus('no answer');
    }
  } finally {
    busy(false);
  }
}

async function loadExample(name) {
  busy(true);
  try {
    clearError();
    const request = await call(`/viewer/examples/${encodeURIComponent(name)}.json`);
    $('example').value = name;
    await planRequest(request, name);
  } catch (err) {
    showError(err);
  } finally {
    busy(false);
  }
}

async function openFile(file) {
  if (/\.(gltf|glb)$/i.test(file.name)) {
    busy(true);
    try {
      clearError();
      resetAnswer();
      state.gltf = await loadGltf(URL.createObjectURL(file), view);
      showHint();
      // The camera on what was opened, from the front (+Z, where the figure faces).
      const box = state.gltf.bounds();
      if (box) view.frame(box.min, box.max, -1);
      setStatus(`glTF ${file.name}: ${state.gltf.animations.length} animation(s), ${fmt(state.gltf.duration)} s`);
      state.span = [0, state.gltf.duration > 0 ? state.gltf.duration : 1];
      $('scrub').min = state.span[0];
      $('scrub').max = state.span[1];
      timeline.set({ span: state.span, keyframes: [], corrections: [], unresolved: [], warnings: [] });
      setTime(0);
    } catch (err) {
      showError(userError(`cannot open ${file.name} as glTF: ${err.message || err}`));
    } finally {
      busy(false);
    }
    return;
  }
  const text = await file.text();
  parseAndPlan(text, file.name);
}

function parseAndPlan(text, what) {
  let request;
  try {
    request = JSON.parse(text);
  } catch (err) {
    showError(userError(`${what} is not JSON: ${err.message}`));
    return;
  }
  $('example').value = '';
  planRequest(request, null);
}

// ------------------------------------------------------------------ show

/** Forgets the answer shown (a glTF file is shown on its own). */
function resetAnswer() {
  state.generation++;
  state.mobilityGeneration++;
  state.answer = state.request = state.spec = state.sk = null;
  state.correction = state.candidate = -1;
  state.ghosts = [];
  state.checks = {};
  state.mobilityPoint = null;
  view.clear();
  timeline.set({ span: [0, 1], keyframes: [], corrections: [], unresolved: [], warnings: [] });
  for (const id of ['corrections', 'unresolved', 'warnings']) {
    $(id).textContent = '';
    $(id).append(li('none', 'none'));
  }
  $('candidate').textContent = '';
  delete $('candidate').dataset.index;
  $('mobility').textContent = '';
  $('ghost-count').textContent = '';
  state.shownGhosts = [];
  renderChecks();
  showHint();
}

function show(request, answer, spec) {
  const sk = M.buildSkeleton(spec);
  const obstacles = request.obstacles || [];
  state.gltf = null; // setScene below clears the view, a glTF scene with it
  state.request = request;
  state.answer = answer;
  state.spec = spec;
  state.sk = sk;
  state.triangles = obstacles.map((o) => obstacleTriangles(o.shape));
  state.corrected = M.keyframeSpline(sk, answer.keyframes);
  state.original = M.keyframeSpline(sk, answer.keyframes.filter((k) => !k.inserted));
  state.span = state.corrected.span;
  state.checks = {};
  view.setScene(sk, obstacles, state.triangles);
  showHint();

  checkSpline(answer);

  frameCamera(answer, obstacles);

  const s = answer.stats;
  setStatus(
    `${answer.status === 'collision_free' ? 'collision-free' : 'unresolved'} · ` +
      `${answer.keyframes.length} keyframes (${answer.keyframes.filter((k) => k.inserted).length} inserted) · ` +
      `${answer.corrections.length} correction(s) · ${s.candidates_evaluated} candidates · ${fmt(s.elapsed_ms, 1)} ms`,
  );
  document.body.dataset.answerStatus = answer.status;
  listAnswer(answer, (k) => {
    focusCorrection(k);
    setTime(answer.corrections[k].time);
  });
  timeline.set({
    span: state.span,
    keyframes: answer.keyframes,
    corrections: answer.corrections,
    unresolved: answer.unresolved,
    warnings: answer.warnings,
  });
  $('scrub').min = state.span[0];
  $('scrub').max = state.span[1];
  if (answer.corrections.length) {
    focusCorrection(0);
    setTime(answer.corrections[0].time);
  } else {
    state.correction = -1;
    view.setGhosts([]);
    view.setFocus(null);
    view.setMobility(null);
    $('ghost-count').textContent = '';
    $('candidate').textContent = 'No correction in this answer.';
    delete $('candidate').dataset.index;
    $('mobility').textContent = '';
    // Open on the first collision left, if any.
    const u = answer.unresolved[0];
    setTime(u ? (u.interval[0] + u.interval[1]) / 2 : state.span[0]);
  }
  renderChecks();
}

/**
 * The camera on where the action is: the arms over the corrected motion,
 * the joints they hang from, and the obstacles; seen from the front, on
 * the side of the first corrected (or unresolved) arm.
 */
function frameCamera(answer, obstacles) {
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

/** The viewer's spline against the answer's frames (the service's samples of the same spline). */
function checkSpline(answer) {
  if (!answer.frames) return;
  let worst = 0;
  for (const f of answer.frames) {
    const mine = state.corrected.at(f.time);
    const theirs = M.poseVector(state.sk, f.pose);
    for (let i = 0; i < mine.length; i++) worst = Math.max(worst, Math.abs(mine[i] - theirs[i]));
  }
  state.checks.spline = { frames: answer.frames.length, maxDeg: worst };
  if (!(worst <= TOLERANCE.splineDeg)) {
    console.error(`viewer spline differs from the service's frames by ${worst}°`);
  }
}

function renderChecks() {
  const c = state.checks;
  const lines = [];
  if (c.spline) lines.push(`spline vs ${c.spline.frames} answer frames: max ${c.spline.maxDeg.toExponential(2)}°`);
  if (c.fk) lines.push(`forward kinematics vs /v1/mobility: ${c.fk.maxMetres.toExponential(2)} m`);
  if (c.divergence) {
    lines.push(
      `divergence of #${c.divergence.index}: viewer ${fmt(c.divergence.viewer, 4)}° · answer ${fmt(c.divergence.answer, 4)}°`,
    );
  }
  $('checks').textContent = lines.join('\n');
}

// ------------------------------------------------------------ candidates

function armOf(correction) {
  const arm = state.sk.arms.find((a) => a.name === correction.arm);
  if (!arm) throw new Error(`the skeleton has no arm ${correction.arm}`);
  return arm;
}

/** The focused correction's ghosts: the default few (panel.js defaultGhosts), or all with *all candidates*. */
function drawGhosts() {
  const c = state.correction >= 0 ? state.answer.corrections[state.correction] : null;
  const keep = c && !$('all-ghosts').checked ? defaultGhosts(c) : null;
  const shown = state.ghosts.filter((g) => !keep || keep.has(g.index));
  state.shownGhosts = shown.map((g) => g.index);
  view.setGhosts(shown);
  view.showGhosts($('ghosts').checked);
  $('ghost-shown').textContent = c ? `${shown.length} of ${c.candidates.length} drawn` : '';
}

function focusCorrection(k) {
  const answer = state.answer;
  const c = answer.corrections[k];
  state.correction = k;
  const arm = armOf(c);
  // The posture at TCol: the inserted keyframe where it still stands, else the final spline there.
  const kf = answer.keyframes.find((x) => x.correction === k);
  state.basePose = kf ? kf.pose : M.vectorPose(state.sk, state.corrected.at(c.time));
  state.ghosts = c.candidates.map((cand, index) => {
    const frames = M.forward(state.sk, M.poseVector(state.sk, M.overlayPose(state.basePose, cand.pose)));
    return {
      index,
      points: M.armPoints(state.sk, frames, arm),
      task: M.taskPoint(state.sk, frames, arm, c.task),
      colour: M.candidateColour(cand),
    };
  });
  drawGhosts();
  for (const el of $('corrections').children) el.classList.toggle('focus', Number(el.dataset.index) === k);
  timeline.setFocus(k);
  const counts = {};
  for (const cand of c.candidates) counts[cand.status] = (counts[cand.status] || 0) + 1;
  $('ghost-count').textContent = Object.entries(counts)
    .map(([s, n]) => `${n} ${s}`)
    .join(' · ');
  $('ghost-count').dataset.total = c.candidates.length;
  if (c.candidates.length) {
    focusCandidate(c.selected);
  } else {
    // include_candidates false: no ghosts, but the via point's mobility still shows.
    $('candidate').textContent = 'The answer has no candidates (include_candidates was false).';
    delete $('candidate').dataset.index;
    view.setFocus(null);
    showMobility(k, -1, state.basePose);
  }
}

function focusCandidate(i) {
  const c = state.answer.corrections[state.correction];
  const cand = c.candidates[i];
  state.candidate = i;
  const arm = armOf(c);
  const pose = M.overlayPose(state.basePose, cand.pose);
  const segs = M.limbSegments(state.sk, M.forward(state.sk, M.poseVector(state.sk, pose)));
  view.setFocus([arm.upper, arm.lower, arm.hand].filter((l) => l >= 0).map((l) => segs[l]));
  const panel = $('candidate');
  panel.dataset.index = i;
  panel.dataset.status = cand.status;
  panel.dataset.divergence = cand.divergence_deg === null ? '' : String(cand.divergence_deg);
  const text = candidateLines(state.sk, arm, c, state.correction, i);
  panel.dataset.taskLimb = text.taskLimb;
  panel.dataset.reasonLimb = text.reasonLimb || '';
  panel.textContent = text.lines.join('\n');
  if (cand.eigenvalues) showMobility(state.correction, i, pose);
  else {
    state.mobilityGeneration++;
    view.setMobility(null);
    $('mobility').textContent = `no mobility: discarded (${cand.status}) before the model was evaluated`;
  }
}

/** Asks the service for the mobility of `pose` and draws it with the segment to the obstacle. */
async function showMobility(k, i, pose) {
  const generation = ++state.mobilityGeneration;
  const c = state.answer.corrections[k];
  const request = state.request;
  const body = { skeleton: request.skeleton === undefined ? 'adult-50th' : request.skeleton, pose, arm: c.arm, point: c.task };
  busy(true);
  try {
    const m = await call('/v1/mobility', body);
    if (generation !== state.mobilityGeneration) return;
    const sk = state.sk;
    const arm = armOf(c);
    const frames = M.forward(sk, M.poseVector(sk, pose));
    // Forward kinematics of the viewer against the service's positions.
    const mine = { shoulder: frames[arm.shoulder].p, elbow: frames[arm.elbow].p, point: M.taskPoint(sk, frames, arm, c.task) };
    const fkErr = Math.max(...['shoulder', 'elbow', 'point'].map((p) => M.dist(mine[p], m.positions[p])));
    state.checks.fk = { maxMetres: fkErr };
    if (!(fkErr <= TOLERANCE.fkMetres)) console.error(`viewer forward kinematics differ from /v1/mobility by ${fkErr} m`);
    const E = m.positions.point;
    const closest = closestToTarget(c.obstacle, E, frames);
    const angle = M.divergenceDeg(m, M.sub(closest, E));
    const cand = i >= 0 ? c.candidates[i] : null;
    if (cand) {
      state.checks.divergence = { index: i, viewer: angle, answer: cand.divergence_deg };
      const exact = !['mesh'].includes(obstacleShape(c.obstacle));
      if (exact && !(Math.abs(angle - cand.divergence_deg) <= TOLERANCE.divergenceDeg)) {
        console.error(`divergence of candidate #${i}: viewer ${angle}°, answer ${cand.divergence_deg}°`);
      }
    }
    state.mobilityPoint = E;
    view.setMobility({ point: E, eigenvalues: m.eigenvalues, eigenvectors: m.eigenvectors, ellipsoid: m.ellipsoid, closest });
    $('mobility').textContent =
      `mobility at the ${c.task} point (POST /v1/mobility)\n` +
      `ellipsoid   ${m.ellipsoid}; eigenvalues ${m.eigenvalues.map((x) => fmt(x, 4)).join(', ')} 1/kg\n` +
      `preferred   ${m.ellipsoid === 'plane' ? 'plane ⟂ ' + m.plane_normal.map((x) => fmt(x)).join(', ') : 'axis ' + m.preferred_axis.map((x) => fmt(x)).join(', ')}\n` +
      `to obstacle ${fmt(M.dist(E, closest), 4)} m; angle to the preferred set ${fmt(angle, 3)}°`;
    renderChecks();
  } catch (err) {
    if (generation === state.mobilityGeneration) {
      view.setMobility(null);
      $('mobility').textContent = `no mobility: ${err.message}`;
      if (!(err instanceof Problem)) console.error(err);
    }
  } finally {
    busy(false);
  }
}

function obstacleShape(id) {
  const o = (state.request.obstacles || []).find((x) => x.id === id);
  return o ? o.shape.type : 'limb';
}

/** The closest point of a correction's obstacle (an obstacle id, or a body limb for a self-collision). */
function closestToTarget(id, p, frames) {
  const obstacles = state.request.obstacles || [];
  const i = obstacles.findIndex((o) => o.id === id);
  if (i >= 0) return M.closestOnObstacle(obstacles[i], p, state.triangles[i]);
  const seg = M.limbSegments(state.sk, frames).find((s) => s.name === id);
  if (!seg) throw new Error(`no obstacle or limb named ${id}`);
  return M.closestOnCapsule(p, seg.a, seg.b, seg.radius);
}

// -------------------------------------------------------------- playback

function setTime(t) {
  const [t0, t1] = state.span;
  state.t = Math.min(t1, Math.max(t0, t));
  $('scrub').value = state.t;
  $('time').textContent = `${fmt(state.t)} s`;
  timeline.setTime(state.t);
  if (state.gltf) {
    state.gltf.seek(state.t);
    return;
  }
  if (!state.sk) return;
  const pose = (spline) => M.limbSegments(state.sk, M.forward(state.sk, spline.at(state.t)));
  const corrected = state.motion !== 'original' ? pose(state.corrected) : null;
  const original = state.motion !== 'corrected' ? pose(state.original) : null;
  view.pose(corrected, original);
}

function setPlaying(on) {
  state.playing = on;
  $('play').textContent = on ? 'Pause' : 'Play';
  if (on && state.t >= state.span[1]) setTime(state.span[0]);
}

let last = performance.now();
function tick(now) {
  // Real time, however slowly frames come; a long gap (a hidden tab) is a pause.
  const gap = (now - last) / 1000;
  const dt = gap > 1 ? 0 : gap;
  last = now;
  if (state.playing) {
    let t = state.t + dt * state.speed;
    if (t > state.span[1]) t = state.span[0];
    setTime(t);
  }
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);

// ------------------------------------------------------------------ wiring

$('play').addEventListener('click', () => setPlaying(!state.playing));
$('speed').addEventListener('change', (e) => {
  state.speed = Number(e.target.value);
});
$('scrub').addEventListener('input', (e) => setTime(Number(e.target.value)));
for (const r of document.querySelectorAll('input[name=motion]')) {
  r.addEventListener('change', (e) => {
    state.motion = e.target.value;
    setTime(state.t);
  });
}
$('ghosts').addEventListener('change', (e) => view.showGhosts(e.target.checked));
$('all-ghosts').addEventListener('change', () => state.correction >= 0 && drawGhosts());
// Space plays and pauses, unless typing in a field (or on a button, which Space presses).
window.addEventListener('keydown', (e) => {
  if (e.code !== 'Space' && e.key !== ' ') return;
  const t = e.target;
  if (t && (t.isContentEditable || ['INPUT', 'TEXTAREA', 'SELECT', 'BUTTON'].includes(t.tagName))) return;
  e.preventDefault();
  setPlaying(!state.playing);
});
$('close-up').addEventListener('click', () => {
  if (state.mobilityPoint) view.closeUp(state.mobilityPoint, 0.3);
});
$('example').addEventListener('change', (e) => e.target.value && loadExample(e.target.value));
$('plan').addEventListener('click', () => parseAndPlan($('request').value, 'the request'));
$('file').addEventListener('change', (e) => e.target.files[0] && openFile(e.target.files[0]));
$('token').value = sessionStorage.getItem('viapoint-token') || '';
$('token').addEventListener('change', (e) => sessionStorage.setItem('viapoint-token', e.target.value.trim()));
$('token-form').addEventListener('submit', (e) => e.preventDefault());

// A click (not a drag of the camera) on a ghost's dot focuses that candidate.
let down = null;
$('view').addEventListener('pointerdown', (e) => {
  down = { x: e.clientX, y: e.clientY };
});
$('view').addEventListener('pointerup', (e) => {
  if (!down || Math.hypot(e.clientX - down.x, e.clientY - down.y) > 4 || state.correction < 0) return;
  const rect = $('view').getBoundingClientRect();
  const i = view.pick(e.clientX - rect.left, e.clientY - rect.top);
  if (i >= 0) focusCandidate(i);
});

// Drop a request (.json) or a glTF file anywhere on the page, or text.
window.addEventListener('dragover', (e) => {
  e.preventDefault();
  document.body.classList.add('dropping');
});
window.addEventListener('dragleave', () => document.body.classList.remove('dropping'));
window.addEventListener('drop', (e) => {
  e.preventDefault();
  document.body.classList.remove('dropping');
  const file = e.dataTransfer.files[0];
  if (file) openFile(file);
  else if (e.dataTransfer.getData('text')) parseAndPlan(e.dataTransfer.getData('text'), 'the dropped text');
});

// ------------------------------------------------------------------ start

/** For the browser test and the console: the state and a few probes. */
window.viapointViewer = {
  state,
  model: M,
  /** CSS pixels on the 3D canvas of a world point. */
  project: (p) => view.project(p),
  /** The first surface drawn at (x, y) on the canvas (scene.js View.hitAt). */
  hitAt: (x, y) => view.hitAt(x, y),
  /** Candidate i's dot on the canvas, and whether it is drawn (the ghosts on and i among those shown). */
  candidateDot: (i) =>
    Object.assign(view.project(state.ghosts[i].task), { drawn: $('ghosts').checked && state.shownGhosts.includes(i) }),
  /** Where candidate i's dot is drawn on the canvas. */
  candidateOnCanvas: (i) => view.project(state.ghosts[i].task),
  /** World points that must show the figure (its limbs' midpoints) and each obstacle (along its axis). */
  probes() {
    const segs = M.limbSegments(state.sk, M.forward(state.sk, state.corrected.at(state.t)));
    const limbs = segs.map((s) => M.scale(M.add(s.a, s.b), 0.5));
    const obstacles = (state.request.obstacles || []).map((o) => {
      const q = M.quatNormalize(o.rotation || M.QUAT_IDENTITY);
      const hh = o.shape.half_height || 0;
      return [-0.6, -0.3, 0, 0.3, 0.6].map((f) => M.add(o.position, M.rotate(q, [0, f * hh, 0])));
    });
    return { figure: limbs, obstacles };
  },
  /** CSS pixels across the timeline canvas of a time, and the rows' heights. */
  timelineX: (t) => timeline.x(t),
  timelineRows: () => timeline.rows,
  /** The time axis's labels as drawn: `[{t, text}]`. */
  timelineLabels: () => timeline.labels || [],
  /** Shows candidate i of the focused correction in the panel, as a click on its dot does. */
  focusCandidate: (i) => focusCandidate(i),
  frames: () => view.frameCount || 0,
  /** The camera back where a new answer puts it. */
  reframe: () => frameCamera(state.answer, state.request.obstacles || []),
  view,
  loadGltf: (url) => loadGltf(url, view),
};

async function start() {
  legend();
  busy(true);
  try {
    const list = await call('/viewer/examples');
    for (const name of list.examples) {
      const o = document.createElement('option');
      o.value = o.textContent = name;
      $('example').append(o);
      const b = document.createElement('button');
      b.type = 'button';
      b.textContent = name;
      b.dataset.example = name;
      b.addEventListener('click', () => loadExample(name));
      $('hint-examples').append(b);
    }
    const wanted = new URLSearchParams(location.search).get('example');
    if (wanted) {
      if (list.examples.includes(wanted)) await loadExample(wanted);
      else showError(userError(`no built-in example ${wanted}; the examples are ${list.examples.join(', ')}`));
    }
  } catch (err) {
    showError(err);
  } finally {
    busy(false);
  }
}
start();
