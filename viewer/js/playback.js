// Playback: the time shown (the scrub bar, the timeline, the figure posed
// in the corrected motion, the original or both, or a glTF's animation)
// and the clock that advances it while playing.

import * as M from './model.js';
import { Timeline } from './timeline.js';
import { fmt } from './panel.js';
import { $, state, view } from './page.js';

/** The timeline under the 3D view (timeline.js); a click or drag on it sets the time. */
export const timeline = new Timeline($('timeline'), (t) => setTime(t));

/** Shows time `t` (clamped to the span): the scrub bar, the timeline and the figure posed, or the glTF's animation. */
export function setTime(t) {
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

export function setPlaying(on) {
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

/** Starts the clock: every animation frame advances the time while playing. */
export function startClock() {
  requestAnimationFrame(tick);
}
