// The candidates of the focused correction: their ghosts, the diagnostics
// of the focused one, and its mobility ellipsoid from POST /v1/mobility
// with the segment to the obstacle.

import * as M from './model.js';
import { candidateLines, defaultGhosts, fmt } from './panel.js';
import { $, busy, call, Problem, state, view } from './page.js';
import { checkDivergence, checkForwardKinematics, renderChecks } from './checks.js';
import { timeline } from './playback.js';

function armOf(correction) {
  const arm = state.sk.arms.find((a) => a.name === correction.arm);
  if (!arm) throw new Error(`the skeleton has no arm ${correction.arm}`);
  return arm;
}

/** The focused correction's ghosts: the default few (panel.js defaultGhosts), or all with *all candidates*. */
export function drawGhosts() {
  const c = state.correction >= 0 ? state.answer.corrections[state.correction] : null;
  const keep = c && !$('all-ghosts').checked ? defaultGhosts(c) : null;
  const shown = state.ghosts.filter((g) => !keep || keep.has(g.index));
  state.shownGhosts = shown.map((g) => g.index);
  view.setGhosts(shown);
  view.showGhosts($('ghosts').checked);
  $('ghost-shown').textContent = c ? `${shown.length} of ${c.candidates.length} drawn` : '';
}

/** Focuses correction k: its ghosts, its counts, and its chosen candidate (or, without candidates, its via point's mobility). */
export function focusCorrection(k) {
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

/** Focuses candidate i of the focused correction: its arm drawn, its diagnostics, its mobility. */
export function focusCandidate(i) {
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
    checkForwardKinematics(mine, m.positions);
    const E = m.positions.point;
    const closest = closestToTarget(c.obstacle, E, frames);
    const angle = M.divergenceDeg(m, M.sub(closest, E));
    const cand = i >= 0 ? c.candidates[i] : null;
    if (cand) checkDivergence(i, cand, angle, !['mesh'].includes(obstacleShape(c.obstacle)));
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
