// The viewer's own recomputations against the service's answers: the
// keyframe spline, forward kinematics and the focused candidate's
// divergence must agree within TOLERANCE (a console error otherwise, which
// fails the browser test); the Checks panel shows the numbers.

import * as M from './model.js';
import { fmt } from './panel.js';
import { $, state } from './page.js';

/** Angles, positions and divergences the viewer recomputes must agree with the service's to these. */
const TOLERANCE = { splineDeg: 1e-6, fkMetres: 1e-9, divergenceDeg: 1e-6 };

/** The viewer's spline against the answer's frames (the service's samples of the same spline). */
export function checkSpline(answer) {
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

/** The viewer's shoulder, elbow and task point (`mine`) against /v1/mobility's `positions`. */
export function checkForwardKinematics(mine, positions) {
  const fkErr = Math.max(...['shoulder', 'elbow', 'point'].map((p) => M.dist(mine[p], positions[p])));
  state.checks.fk = { maxMetres: fkErr };
  if (!(fkErr <= TOLERANCE.fkMetres)) console.error(`viewer forward kinematics differ from /v1/mobility by ${fkErr} m`);
}

/**
 * The viewer's divergence `angle` of candidate #i against the answer's;
 * compared only when `exact` (not for a mesh obstacle, whose inside the
 * viewer does not test).
 */
export function checkDivergence(i, cand, angle, exact) {
  state.checks.divergence = { index: i, viewer: angle, answer: cand.divergence_deg };
  if (exact && !(Math.abs(angle - cand.divergence_deg) <= TOLERANCE.divergenceDeg)) {
    console.error(`divergence of candidate #${i}: viewer ${angle}°, answer ${cand.divergence_deg}°`);
  }
}

/** The Checks panel: the numbers of the checks made so far. */
export function renderChecks() {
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
