// What the page's modules share: the state, the 3D view, the calls to the
// service (with the API token entered), and the page's own signals — busy
// and drawn (`body[data-state]`, `body[data-drawn]`), the hint, the status
// line and the error box.

import { View } from './scene.js';

export const $ = (id) => document.getElementById(id);

export const state = {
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

export const view = (() => {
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

// ------------------------------------------------------------------ calls

export class Problem extends Error {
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

export async function call(path, body) {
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

export function busy(on) {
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
export function showHint() {
  $('hint').hidden = !!(state.answer || state.gltf);
}

export function showError(err) {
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

export function clearError() {
  $('error').hidden = true;
  $('error').textContent = '';
}

export function setStatus(text) {
  $('status').textContent = text;
}

/** An error the page words for the user (shown, not logged to the console). */
export function userError(message) {
  const e = new Error(message);
  e.userFacing = true;
  return e;
}
