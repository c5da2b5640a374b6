// The viewer's page: feeds a request to POST /v1/plan (an example, a pasted
// or dropped request), draws the answer, plays the original and corrected
// motion, lists corrections, unresolved collisions and warnings, shows the
// candidates of a correction as ghosts with their diagnostics, and asks
// POST /v1/mobility for the ellipsoid of the focused candidate.
//
// This module wires the page's controls and starts it; the rest is in
// page.js (shared state, calls, signals), feed.js (requests and files in),
// answer.js (an answer shown), camera.js, candidates.js (ghosts,
// diagnostics, mobility), checks.js, playback.js, and panel.js, scene.js,
// timeline.js, gltf.js and model.js below them.

import * as M from './model.js';
import { loadGltf } from './gltf.js';
import { legend } from './panel.js';
import { $, busy, call, showError, state, userError, view } from './page.js';
import { loadExample, openFile, parseAndPlan } from './feed.js';
import { closeUp, frameCamera } from './camera.js';
import { drawGhosts, focusCandidate } from './candidates.js';
import { setPlaying, setTime, startClock, timeline } from './playback.js';

startClock();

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
$('close-up').addEventListener('click', closeUp);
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
