// Showing an answer of POST /v1/plan: the figure and obstacles, the two
// motions, the status line, the lists and the timeline, opened on the
// first correction (or the first collision left); and forgetting it.

import * as M from './model.js';
import { obstacleTriangles } from './scene.js';
import { fmt, li, listAnswer } from './panel.js';
import { $, setStatus, showHint, state, view } from './page.js';
import { frameCamera } from './camera.js';
import { focusCorrection } from './candidates.js';
import { checkSpline, renderChecks } from './checks.js';
import { setTime, timeline } from './playback.js';

/** Forgets the answer shown (a glTF file is shown on its own). */
export function resetAnswer() {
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

/** Shows `answer`, the service's answer to `request`, with `spec` the skeleton it names. */
export function show(request, answer, spec) {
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
