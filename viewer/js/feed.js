// Feeding the page: a request to POST /v1/plan (a built-in example, a
// pasted or dropped request, an opened .json file), or a glTF file opened
// on its own.

import { loadGltf } from './gltf.js';
import { fmt } from './panel.js';
import { $, busy, call, clearError, setStatus, showError, showHint, state, userError, view } from './page.js';
import { resetAnswer, show } from './answer.js';
import { frameGltf } from './camera.js';
import { setTime, timeline } from './playback.js';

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

export async function loadExample(name) {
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

export async function openFile(file) {
  if (/\.(gltf|glb)$/i.test(file.name)) {
    busy(true);
    try {
      clearError();
      resetAnswer();
      state.gltf = await loadGltf(URL.createObjectURL(file), view);
      showHint();
      frameGltf(state.gltf);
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

export function parseAndPlan(text, what) {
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
