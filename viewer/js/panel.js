// The side panel's text: the lists of corrections, unresolved collisions
// and warnings, the ghosts' legend, a candidate's diagnostics (naming the
// limb each number belongs to), and which candidates are drawn as ghosts
// by default.

import * as M from './model.js';

const $ = (id) => document.getElementById(id);

export function li(text, cls) {
  const el = document.createElement('li');
  el.textContent = text;
  if (cls) el.className = cls;
  return el;
}

export function fmt(x, digits = 3) {
  return x === null || x === undefined ? '—' : Number(x).toFixed(digits);
}

/** How many valid candidates, the most stable first, are drawn besides the chosen one and those passed over for their path. */
export const BEST_VALID = 5;

/**
 * The candidates drawn as ghosts unless *all candidates* is on: the
 * chosen via posture, the BEST_VALID most stable other valid ones, and
 * every one passed over for its path (`path_collides`).
 */
export function defaultGhosts(correction) {
  const cands = correction.candidates;
  const valid = cands
    .map((c, i) => [c, i])
    .filter(([c, i]) => c.status === 'valid' && i !== correction.selected && c.divergence_deg !== null)
    .sort((a, b) => a[0].divergence_deg - b[0].divergence_deg)
    .slice(0, BEST_VALID)
    .map(([, i]) => i);
  const path = cands.map((c, i) => (c.status === 'path_collides' ? i : -1)).filter((i) => i >= 0);
  return new Set([correction.selected, ...valid, ...path].filter((i) => i >= 0 && i < cands.length));
}

/** The limb a candidate's reason is about (`r_hand within …`, `on the path: r_hand within …`), if it names one. */
export function reasonLimb(sk, reason) {
  const m = /^(?:on the path: )?([\w.-]+) within /.exec(reason || '');
  return m && sk.limbIndex.has(m[1]) ? m[1] : null;
}

/** The limb whose distance a candidate's `distance` is: the one ending at the task point (contract: the task limb). */
export function taskLimb(sk, arm, task) {
  const i = task === 'elbow' ? arm.upper : arm.hand >= 0 ? arm.hand : arm.lower;
  return sk.limbs[i].name;
}

/** The diagnostics panel's lines for candidate i of correction c (k its index). */
export function candidateLines(sk, arm, c, k, i) {
  const cand = c.candidates[i];
  const lines = [
    `candidate #${i} of correction #${k}${i === c.selected ? ' — the chosen via point' : ''}`,
    `status      ${cand.status}`,
  ];
  const own = reasonLimb(sk, cand.reason);
  if (cand.reason) lines.push(`reason      ${cand.reason}`);
  const tl = taskLimb(sk, arm, c.task);
  lines.push(
    `divergence  ${cand.divergence_deg === null ? '— (not valid by itself)' : `${fmt(cand.divergence_deg, 3)}°`}` +
      ` (at the ${c.task} point)`,
    `ellipsoid   ${cand.ellipsoid || '—'}`,
    `eigenvalues ${cand.eigenvalues ? cand.eigenvalues.map((x) => fmt(x, 4)).join(', ') + ' 1/kg' : '—'}`,
    `distance    ${fmt(cand.distance, 4)} m (${tl}, the task limb, to ${c.obstacle})`,
  );
  if (own && own !== tl) lines.push(`            the reason is about ${own}, not the task limb ${tl}`);
  lines.push(`collision   ${c.limb} ↔ ${c.obstacle} (the limb this correction clears)`);
  for (const [j, a] of Object.entries(cand.pose)) lines.push(`${j.padEnd(11)} [${a.map((x) => fmt(x, 2)).join(', ')}]°`);
  return { lines, reasonLimb: own, taskLimb: tl };
}

export function legend() {
  const el = $('legend');
  const items = [
    ['valid 0°', M.divergenceColour(0)],
    ['45°', M.divergenceColour(45)],
    ['90°', M.divergenceColour(90)],
    ...Object.entries(M.STATUS_COLOURS),
  ];
  el.textContent = '';
  for (const [name, colour] of items) {
    const s = document.createElement('span');
    s.textContent = name;
    s.style.setProperty('--c', colour);
    el.append(s);
  }
}

/** The lists of corrections (each calling `onPick(k)` when clicked), unresolved collisions and warnings. */
export function listAnswer(answer, onPick) {
  const ul = $('corrections');
  ul.textContent = '';
  answer.corrections.forEach((c, k) => {
    const el = li(
      `#${k} TCol ${fmt(c.time)} s · ${c.arm} ${c.limb} ↔ ${c.obstacle} (${c.task})\n` +
        `   collision [${fmt(c.interval[0])}, ${fmt(c.interval[1])}] s · via #${c.selected} at ${fmt(c.divergence_deg, 2)}° · ` +
        `${c.candidates_evaluated} candidates`,
      'correction',
    );
    el.dataset.index = k;
    el.dataset.time = c.time;
    el.dataset.obstacle = c.obstacle;
    el.style.whiteSpace = 'pre-wrap';
    el.addEventListener('click', () => onPick(k));
    ul.append(el);
  });
  if (!answer.corrections.length) ul.append(li('none', 'none'));

  const un = $('unresolved');
  un.textContent = '';
  for (const u of answer.unresolved) {
    const el = li(`${u.arm} ${u.limb} ↔ ${u.obstacle} [${fmt(u.interval[0])}, ${fmt(u.interval[1])}] s: ${u.reason}`, 'unresolved');
    el.dataset.reason = u.reason;
    un.append(el);
  }
  if (!answer.unresolved.length) un.append(li('none', 'none'));

  const wn = $('warnings');
  wn.textContent = '';
  for (const w of answer.warnings) {
    wn.append(li(`${w.kind}: ${w.joint}.${w.dof} in [${fmt(w.interval[0])}, ${fmt(w.interval[1])}] s, worst ${fmt(w.angle, 2)}°`, 'warning'));
  }
  if (!answer.warnings.length) wn.append(li('none', 'none'));
}
