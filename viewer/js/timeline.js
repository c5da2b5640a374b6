// The timeline under the 3D view: the animation's span, its keyframes
// (input ones grey, inserted ones orange with their correction's number),
// each correction's collision interval with its TCol, the collisions left
// unresolved in red, the joint-limit warnings in amber, the playhead, and
// a time axis labelled in seconds. Every mark is named: keyframes by their
// index (inserted ones `via #k`), collision intervals by correction, limb
// and obstacle. Click or drag to scrub.

const ROW = { keys: 14, corrections: 36, unresolved: 58, warnings: 72, axis: 84 };

/** A tick step of 1, 2 or 5 × 10ⁿ s giving at most `n` ticks over `span` seconds. */
export function tickStep(span, n) {
  const raw = span / Math.max(1, n);
  const p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw);
}
const PAD = 12;

export class Timeline {
  constructor(canvas, onSeek) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.data = null;
    this.time = 0;
    this.focus = -1;
    this.rows = ROW;
    let dragging = false;
    const seek = (ev) => {
      if (!this.data) return;
      const rect = canvas.getBoundingClientRect();
      onSeek(this.timeAt(ev.clientX - rect.left));
    };
    canvas.addEventListener('pointerdown', (ev) => {
      dragging = true;
      canvas.setPointerCapture(ev.pointerId);
      seek(ev);
    });
    canvas.addEventListener('pointermove', (ev) => dragging && seek(ev));
    canvas.addEventListener('pointerup', () => {
      dragging = false;
    });
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** `{span: [t0, t1], keyframes, corrections, unresolved, warnings}` of an answer. */
  set(data) {
    this.data = data;
    this.draw();
  }

  setTime(t) {
    this.time = t;
    this.draw();
  }

  setFocus(k) {
    this.focus = k;
    this.draw();
  }

  x(t) {
    const [t0, t1] = this.data.span;
    const w = this.canvas.clientWidth;
    return PAD + ((t - t0) / (t1 - t0 || 1)) * (w - 2 * PAD);
  }

  timeAt(x) {
    const [t0, t1] = this.data.span;
    const w = this.canvas.clientWidth;
    const f = Math.min(1, Math.max(0, (x - PAD) / (w - 2 * PAD)));
    return t0 + f * (t1 - t0);
  }

  /** `text` beside the span [x0, x1] at baseline y: after it, or before it when it would leave the canvas. */
  sideLabel(text, x0, x1, y, colour) {
    const g = this.ctx;
    g.fillStyle = colour;
    const width = g.measureText(text).width;
    if (x1 + 4 + width <= this.canvas.clientWidth - 2) {
      g.textAlign = 'left';
      g.fillText(text, x1 + 4, y);
    } else {
      g.textAlign = 'right';
      g.fillText(text, x0 - 4, y);
    }
    g.textAlign = 'left';
  }

  draw() {
    const c = this.canvas;
    const w = c.clientWidth;
    const h = c.clientHeight;
    if (c.width !== w || c.height !== h) {
      c.width = w;
      c.height = h;
    }
    const g = this.ctx;
    g.clearRect(0, 0, w, h);
    g.fillStyle = '#15181d';
    g.fillRect(0, 0, w, h);
    if (!this.data) return;
    const d = this.data;
    g.font = '11px sans-serif';
    g.strokeStyle = '#3a4049';
    g.beginPath();
    g.moveTo(this.x(d.span[0]), ROW.keys);
    g.lineTo(this.x(d.span[1]), ROW.keys);
    g.stroke();
    // The time axis: ticks and labels in seconds.
    const step = tickStep(d.span[1] - d.span[0] || 1, Math.floor((w - 2 * PAD) / 70));
    this.labels = [];
    g.fillStyle = '#9aa3ad';
    g.strokeStyle = '#3a4049';
    g.textAlign = 'center';
    const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
    for (let t = Math.ceil(d.span[0] / step - 1e-9) * step; t <= d.span[1] + 1e-9; t += step) {
      const x = Math.round(this.x(t)) + 0.5;
      g.beginPath();
      g.moveTo(x, ROW.axis - 4);
      g.lineTo(x, ROW.axis);
      g.stroke();
      const text = `${t.toFixed(digits)} s`;
      g.fillText(text, x, ROW.axis + 12);
      this.labels.push({ t, text });
    }
    g.textAlign = 'left';
    // Collision intervals and TCol of each correction, named.
    d.corrections.forEach((cr, k) => {
      const x0 = this.x(cr.interval[0]);
      const x1 = this.x(cr.interval[1]);
      g.fillStyle = k === this.focus ? 'rgba(47,111,208,0.9)' : 'rgba(47,111,208,0.55)';
      g.fillRect(x0, ROW.corrections - 7, Math.max(2, x1 - x0), 14);
      g.fillStyle = '#e8eaed';
      g.fillText(`#${k} ${cr.limb || ''} ↔ ${cr.obstacle}`, x0 + 3, ROW.corrections + 4);
      // Three pixels wide, on whole pixels, over the name.
      const xt = Math.round(this.x(cr.time)) + 0.5;
      g.strokeStyle = '#ffea00';
      g.lineWidth = 3;
      g.beginPath();
      g.moveTo(xt, ROW.corrections - 10);
      g.lineTo(xt, ROW.corrections + 10);
      g.stroke();
      g.lineWidth = 1;
    });
    for (const u of d.unresolved) {
      const x0 = this.x(u.interval[0]);
      const x1 = this.x(u.interval[1]);
      g.fillStyle = 'rgba(229,57,53,0.8)';
      g.fillRect(x0, ROW.unresolved - 5, Math.max(2, x1 - x0), 10);
      this.sideLabel(`unresolved ${u.limb} ↔ ${u.obstacle}`, x0, x1, ROW.unresolved + 4, '#ef9a9a');
    }
    for (const wn of d.warnings) {
      const x0 = this.x(wn.interval[0]);
      const x1 = this.x(wn.interval[1]);
      g.fillStyle = 'rgba(255,179,0,0.7)';
      g.fillRect(x0, ROW.warnings - 3, Math.max(2, x1 - x0), 6);
    }
    // Keyframes: input ones as ticks, inserted ones as diamonds.
    let input = 0;
    for (const kf of d.keyframes) {
      const x = this.x(kf.time);
      this.sideLabel(kf.inserted ? `via #${kf.correction ?? '?'}` : `key ${input++}`, x - 6, x + 6, ROW.keys + 4, '#9aa3ad');
      if (kf.inserted) {
        g.fillStyle = '#ff9100';
        g.beginPath();
        g.moveTo(x, ROW.keys - 6);
        g.lineTo(x + 5, ROW.keys);
        g.lineTo(x, ROW.keys + 6);
        g.lineTo(x - 5, ROW.keys);
        g.closePath();
        g.fill();
      } else {
        g.fillStyle = '#b0b6bf';
        g.fillRect(x - 1.5, ROW.keys - 6, 3, 12);
      }
    }
    // Playhead.
    const x = this.x(this.time);
    g.strokeStyle = '#ffffff';
    g.beginPath();
    g.moveTo(x, 2);
    g.lineTo(x, h - 2);
    g.stroke();
  }
}
