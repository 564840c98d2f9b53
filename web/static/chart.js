// thrustlab charts: a small SVG chart library written for this dashboard.
//
//   const c = new TLChart.Chart('speed-chart', { title: 'Speed', xLabel: 'time (s)', yLabel: 'speed (r/min)' });
//   c.addSeries('speed');                          // a line
//   c.addSeries('ref', { dash: '6 4' });           // a dashed line
//   c.addSeries('measured', { kind: 'points' });  // a scatter
//   c.addSeries('live', { capacity: 500 });        // a ring buffer for live data: c.push('live', t, y)
//   c.setData('speed', xs, ys);
//   c.setBand('ci', xs, lo, hi);                   // a shaded band between two curves
//   c.setLabels({ yLabel: 'thrust (kgf)' });       // new labels; c.mapY('live', f) rescales
//
// Rendering is coalesced to one per animation frame and reuses the SVG elements (paths,
// ticks, circles), so live telemetry at 50 Hz does not rebuild the DOM. After each render
// the <svg> carries data-points="N", N = the number of finite points drawn over all series
// (bands excluded); charts are also reachable as window.__charts[id] for tests.
'use strict';

const TLChart = (() => {
  const NS = 'http://www.w3.org/2000/svg';
  const PALETTE = ['#0b63c5', '#d9480f', '#2b8a3e', '#7048e8', '#c2255c', '#5c7080', '#e67700'];
  window.__charts = window.__charts || {};

  function el(tag, attrs, parent) {
    const node = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (parent) parent.appendChild(node);
    return node;
  }

  /** Round tick values covering [lo, hi]: steps of 1, 2 or 5 times a power of ten. */
  function niceTicks(lo, hi, maxTicks = 6) {
    if (!(hi > lo)) return { step: 1, ticks: [lo] };
    const raw = (hi - lo) / Math.max(1, maxTicks);
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const norm = raw / mag;
    const step = (norm <= 1 ? 1 : norm <= 2 ? 2 : norm <= 5 ? 5 : 10) * mag;
    const ticks = [];
    for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) {
      ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    }
    return { step, ticks };
  }

  function tickLabel(v, step) {
    const a = Math.abs(step);
    if (a >= 1e5 || (a < 1e-3 && v !== 0)) return v.toExponential(1);
    const decimals = Math.max(0, -Math.floor(Math.log10(a) + 1e-9));
    return v.toFixed(decimals);
  }

  /** Fixed-capacity FIFO of (x, y) pairs; the oldest pair is dropped when full. */
  class RingBuffer {
    constructor(capacity) {
      this.capacity = capacity;
      this.xs = new Float64Array(capacity);
      this.ys = new Float64Array(capacity);
      this.start = 0;
      this.length = 0;
    }
    push(x, y) {
      const i = (this.start + this.length) % this.capacity;
      this.xs[i] = x;
      this.ys[i] = y;
      if (this.length < this.capacity) this.length += 1;
      else this.start = (this.start + 1) % this.capacity;
    }
    x(i) { return this.xs[(this.start + i) % this.capacity]; }
    y(i) { return this.ys[(this.start + i) % this.capacity]; }
    clear() { this.start = 0; this.length = 0; }
  }

  /** Plain arrays behind the same accessors as RingBuffer. */
  class ArrayData {
    constructor(xs, ys) {
      this.xs = xs || [];
      this.ys = ys || [];
      this.length = Math.min(this.xs.length, this.ys.length);
    }
    push(x, y) { this.xs.push(x); this.ys.push(y); this.length += 1; }
    x(i) { return this.xs[i]; }
    y(i) { return this.ys[i]; }
    clear() { this.xs = []; this.ys = []; this.length = 0; }
  }

  const finite = (v) => typeof v === 'number' && Number.isFinite(v);

  class Chart {
    /**
     * svg: an <svg> element or its id. opts: title, xLabel, yLabel (with units), height
     * (CSS px; the width follows the element, `width` is the fallback), xWindow (show only the last xWindow of x: live plots),
     * yZero (always include y = 0), xRange / yRange ([lo, hi] fixed ranges), empty (text
     * shown without data).
     */
    constructor(svg, opts = {}) {
      this.svg = typeof svg === 'string' ? document.getElementById(svg) : svg;
      if (!this.svg) throw new Error(`chart: no element ${svg}`);
      this.opts = { width: 640, height: 320, yZero: false, empty: 'no data yet', ...opts };
      this.series = new Map();
      this.bands = new Map();
      this.frame = 0;
      this.colorIndex = 0;
      this.legendDirty = true;
      this.build();
      if (this.svg.id) window.__charts[this.svg.id] = this;
      this.render();
    }

    build() {
      const svg = this.svg;
      svg.replaceChildren();
      svg.setAttribute('xmlns', NS);
      svg.classList.add('tl-chart');
      this.bg = el('rect', { x: 0, y: 0, class: 'bg' }, svg);
      this.gGrid = el('g', { class: 'grid' }, svg);
      this.gBands = el('g', { class: 'bands' }, svg);
      this.gSeries = el('g', { class: 'series' }, svg);
      this.gAxes = el('g', { class: 'axes' }, svg);
      this.gLegend = el('g', { class: 'legend' }, svg);
      this.frameRect = el('rect', { class: 'frame' }, this.gAxes);
      if (this.opts.title) {
        this.titleEl = el('text', { y: 17, class: 'title' }, svg);
        this.titleEl.textContent = this.opts.title;
      }
      this.xLabelEl = el('text', { class: 'axis-label', 'text-anchor': 'middle' }, svg);
      this.xLabelEl.textContent = this.opts.xLabel || '';
      this.yLabelEl = el('text', { x: 0, y: 0, class: 'axis-label', 'text-anchor': 'middle' }, svg);
      this.yLabelEl.textContent = this.opts.yLabel || '';
      this.emptyEl = el('text', { class: 'empty', 'text-anchor': 'middle' }, svg);
      this.emptyEl.textContent = this.opts.empty;
      this.xTicks = [];
      this.yTicks = [];
      this.size = null;
      // Lay out in CSS pixels of the element, so that text keeps its size at any width.
      if (window.ResizeObserver) {
        new ResizeObserver(() => this.schedule()).observe(svg);
      }
    }

    /** Places the frame, title and axis labels for the element's current width. */
    layout() {
      const measured = Math.round(this.svg.getBoundingClientRect().width);
      const w = measured > 50 ? measured : this.opts.width;
      const h = this.opts.height;
      const legend = this.legendItems().length > 0;
      if (this.size && this.size.w === w && this.size.h === h && this.size.legend === legend && !this.legendDirty) return;
      this.size = { w, h, legend };
      this.m = { l: 62, r: 14, t: 0, b: 44 };
      const rows = this.renderLegend();
      this.m.t = (this.opts.title ? 28 : 10) + rows * 16 + (rows ? 6 : 0) + 8;
      const { l, r, t, b } = this.m;
      this.svg.setAttribute('viewBox', `0 0 ${w} ${h}`);
      this.svg.setAttribute('height', h);
      this.bg.setAttribute('width', w);
      this.bg.setAttribute('height', h);
      for (const [k, v] of Object.entries({ x: l, y: t, width: Math.max(1, w - l - r), height: Math.max(1, h - t - b) })) {
        this.frameRect.setAttribute(k, v);
      }
      if (this.titleEl) this.titleEl.setAttribute('x', l);
      this.xLabelEl.setAttribute('x', l + (w - l - r) / 2);
      this.xLabelEl.setAttribute('y', h - 8);
      this.yLabelEl.setAttribute('transform', `translate(15 ${t + (h - t - b) / 2}) rotate(-90)`);
      this.emptyEl.setAttribute('x', l + (w - l - r) / 2);
      this.emptyEl.setAttribute('y', t + (h - t - b) / 2);
    }

    nextColor() {
      const c = PALETTE[this.colorIndex % PALETTE.length];
      this.colorIndex += 1;
      return c;
    }

    /** Adds (or replaces) a series. opts: color, kind 'line' | 'points' | 'both', dash, width, capacity, label, hidden. */
    addSeries(name, opts = {}) {
      this.removeSeries(name);
      const s = {
        name,
        label: opts.label || name,
        color: opts.color || this.nextColor(),
        kind: opts.kind || 'line',
        dash: opts.dash || null,
        width: opts.width || 2,
        radius: opts.radius || 3,
        hidden: !!opts.hidden,
        data: opts.capacity ? new RingBuffer(opts.capacity) : new ArrayData([], []),
        path: null,
        dots: null,
        circles: [],
      };
      if (s.kind !== 'points') {
        s.path = el('path', { class: 'line', fill: 'none', stroke: s.color, 'stroke-width': s.width,
          'stroke-linejoin': 'round', 'stroke-linecap': 'round' }, this.gSeries);
        if (s.dash) s.path.setAttribute('stroke-dasharray', s.dash);
      }
      if (s.kind !== 'line') s.dots = el('g', { class: 'dots', fill: s.color }, this.gSeries);
      this.series.set(name, s);
      this.legendDirty = true;
      this.schedule();
      return this;
    }

    removeSeries(name) {
      const s = this.series.get(name);
      if (!s) return this;
      if (s.path) s.path.remove();
      if (s.dots) s.dots.remove();
      this.series.delete(name);
      this.legendDirty = true;
      this.schedule();
      return this;
    }

    has(name) { return this.series.has(name); }

    /** Changes the title and axis labels (a unit chosen anew). */
    setLabels({ title, xLabel, yLabel } = {}) {
      if (title !== undefined && this.titleEl) { this.opts.title = title; this.titleEl.textContent = title; }
      if (xLabel !== undefined) { this.opts.xLabel = xLabel; this.xLabelEl.textContent = xLabel; }
      if (yLabel !== undefined) { this.opts.yLabel = yLabel; this.yLabelEl.textContent = yLabel; }
      this.schedule();
      return this;
    }

    /** Maps every y value of a series in place (live data shown in another unit). */
    mapY(name, fn) {
      const s = this.series.get(name);
      if (!s) return this;
      const d = s.data;
      if (d instanceof RingBuffer) {
        for (let i = 0; i < d.length; i++) {
          const j = (d.start + i) % d.capacity;
          d.ys[j] = fn(d.ys[j]);
        }
      } else {
        d.ys = d.ys.map(fn);
      }
      this.schedule();
      return this;
    }

    setHidden(name, hidden) {
      const s = this.series.get(name);
      if (s) { s.hidden = hidden; this.legendDirty = true; this.schedule(); }
      return this;
    }

    /** Replaces the data of a series (adding it with default options if needed). */
    setData(name, xs, ys) {
      if (!this.series.has(name)) this.addSeries(name);
      const s = this.series.get(name);
      if (s.data instanceof RingBuffer) {
        s.data.clear();
        for (let i = 0; i < Math.min(xs.length, ys.length); i++) s.data.push(xs[i], ys[i]);
      } else {
        s.data = new ArrayData(Array.from(xs || []), Array.from(ys || []));
      }
      this.schedule();
      return this;
    }

    /** Appends one point (live data). */
    push(name, x, y) {
      if (!this.series.has(name)) this.addSeries(name);
      this.series.get(name).data.push(x, y);
      this.schedule();
      return this;
    }

    /** A shaded band between lo(x) and hi(x). opts: color, label. */
    setBand(name, xs, lo, hi, opts = {}) {
      let b = this.bands.get(name);
      if (!b) {
        const color = opts.color || this.nextColor();
        b = { name, label: opts.label || name, color,
          path: el('path', { class: 'band', fill: color, 'fill-opacity': 0.18, stroke: 'none' }, this.gBands) };
        this.bands.set(name, b);
        this.legendDirty = true;
      }
      b.xs = Array.from(xs || []);
      b.lo = Array.from(lo || []);
      b.hi = Array.from(hi || []);
      this.schedule();
      return this;
    }

    removeBand(name) {
      const b = this.bands.get(name);
      if (b) { b.path.remove(); this.bands.delete(name); this.legendDirty = true; this.schedule(); }
      return this;
    }

    /** Removes every series and band. */
    clear() {
      for (const name of [...this.series.keys()]) this.removeSeries(name);
      for (const name of [...this.bands.keys()]) this.removeBand(name);
      this.colorIndex = 0;
      return this;
    }

    /** The last point of a series as {x, y}, or null. */
    last(name) {
      const s = this.series.get(name);
      if (!s || s.data.length === 0) return null;
      return { x: s.data.x(s.data.length - 1), y: s.data.y(s.data.length - 1) };
    }

    /** The points of a series as [[x, y], ...] (tests, exports). */
    points(name) {
      const s = this.series.get(name);
      if (!s) return [];
      const out = [];
      for (let i = 0; i < s.data.length; i++) out.push([s.data.x(i), s.data.y(i)]);
      return out;
    }

    schedule() {
      if (this.frame) return;
      const raf = window.requestAnimationFrame || ((f) => setTimeout(f, 16));
      this.frame = raf(() => {
        this.frame = 0;
        this.render();
      });
    }

    extents() {
      let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
      for (const s of this.series.values()) {
        if (s.hidden) continue;
        for (let i = 0; i < s.data.length; i++) {
          const x = s.data.x(i);
          if (finite(x)) { if (x < x0) x0 = x; if (x > x1) x1 = x; }
        }
      }
      for (const b of this.bands.values()) {
        for (const x of b.xs) if (finite(x)) { if (x < x0) x0 = x; if (x > x1) x1 = x; }
      }
      if (this.opts.xRange) [x0, x1] = this.opts.xRange;
      // Live plots: a window of fixed length that fills from the left, then scrolls.
      if (this.opts.xWindow && finite(x1)) {
        x0 = Math.max(x0, x1 - this.opts.xWindow);
        x1 = x0 + this.opts.xWindow;
      }
      const inX = (x) => finite(x) && x >= x0 && x <= x1;
      for (const s of this.series.values()) {
        if (s.hidden) continue;
        for (let i = 0; i < s.data.length; i++) {
          const y = s.data.y(i);
          if (inX(s.data.x(i)) && finite(y)) { if (y < y0) y0 = y; if (y > y1) y1 = y; }
        }
      }
      for (const b of this.bands.values()) {
        b.xs.forEach((x, i) => {
          if (!inX(x)) return;
          for (const y of [b.lo[i], b.hi[i]]) if (finite(y)) { if (y < y0) y0 = y; if (y > y1) y1 = y; }
        });
      }
      if (this.opts.yRange) [y0, y1] = this.opts.yRange;
      if (this.opts.yZero && finite(y0)) { y0 = Math.min(0, y0); y1 = Math.max(0, y1); }
      if (!finite(x0) || !finite(x1)) return null;
      if (x1 <= x0) { x0 -= 0.5; x1 += 0.5; }
      if (!finite(y0) || !finite(y1)) { y0 = 0; y1 = 1; }
      if (y1 <= y0) { const d = Math.abs(y0) * 0.1 || 1; y0 -= d; y1 += d; }
      else if (!this.opts.yRange) {
        const pad = (y1 - y0) * 0.05;
        if (!(this.opts.yZero && y0 === 0)) y0 -= pad;
        y1 += pad;
      }
      return { x0, x1, y0, y1 };
    }

    /** Sets a tick pool (reusing elements) for one axis. */
    updateTicks(pool, ticks, step, place) {
      for (let i = 0; i < ticks.length; i++) {
        if (!pool[i]) {
          pool[i] = { line: el('line', { class: 'gridline' }, this.gGrid), text: el('text', { class: 'tick' }, this.gAxes) };
        }
        const t = pool[i];
        place(t, ticks[i]);
        t.text.textContent = tickLabel(ticks[i], step);
        t.line.removeAttribute('display');
        t.text.removeAttribute('display');
      }
      for (let i = ticks.length; i < pool.length; i++) {
        pool[i].line.setAttribute('display', 'none');
        pool[i].text.setAttribute('display', 'none');
      }
    }

    legendItems() {
      const items = [...this.series.values()].filter((s) => !s.hidden).map((s) => ({ label: s.label, color: s.color, kind: s.kind, dash: s.dash }))
        .concat([...this.bands.values()].map((b) => ({ label: b.label, color: b.color, kind: 'band' })));
      // A single line needs no legend; its axis label says what it is.
      return items.length >= 2 || (items.length === 1 && items[0].kind === 'band') ? items : [];
    }

    renderLegend() {
      this.legendDirty = false;
      this.gLegend.replaceChildren();
      const items = this.legendItems();
      let rows = items.length ? 1 : 0;
      // Right-aligned rows of their own between the title and the plot frame; an item that
      // does not fit starts a new row.
      const right = this.size.w - this.m.r;
      const left = this.m.l;
      let x = right;
      let y = (this.opts.title ? 28 : 10) + 6;
      for (const it of items.reverse()) {
        const g = el('g', {}, this.gLegend);
        const text = el('text', { y: y + 4, class: 'legend-text', 'text-anchor': 'end', x }, g);
        text.textContent = it.label;
        const measured = typeof text.getComputedTextLength === 'function' ? text.getComputedTextLength() : 0;
        const width = (measured > 0 ? measured : 6.5 * it.label.length) + 6 + 22;
        if (x - width < left && x !== right) {
          rows += 1;
          x = right;
          y += 16;
          text.setAttribute('x', x);
          text.setAttribute('y', y + 4);
        }
        x -= width - 22;
        if (it.kind === 'band') {
          el('rect', { x: x - 16, y: y - 5, width: 16, height: 10, fill: it.color, 'fill-opacity': 0.3 }, g);
        } else if (it.kind === 'points') {
          el('circle', { cx: x - 8, cy: y, r: 3.5, fill: it.color }, g);
        } else {
          const ln = el('line', { x1: x - 18, x2: x - 2, y1: y, y2: y, stroke: it.color, 'stroke-width': 2.5 }, g);
          if (it.dash) ln.setAttribute('stroke-dasharray', it.dash);
        }
        x -= 28;
      }
      return rows;
    }

    render() {
      this.layout();
      const { w, h } = this.size;
      const { l, r, t, b } = this.m;
      const pw = w - l - r;
      const ph = h - t - b;
      const ext = this.extents();
      let count = 0;
      if (!ext) {
        for (const s of this.series.values()) {
          if (s.path) s.path.setAttribute('d', '');
          for (const c of s.circles) c.setAttribute('display', 'none');
        }
        for (const bd of this.bands.values()) bd.path.setAttribute('d', '');
        this.updateTicks(this.xTicks, [], 1, () => {});
        this.updateTicks(this.yTicks, [], 1, () => {});
        this.emptyEl.removeAttribute('display');
        this.svg.removeAttribute('data-points');
        return;
      }
      this.emptyEl.setAttribute('display', 'none');
      const { x0, x1, y0, y1 } = ext;
      const sx = (x) => l + ((x - x0) / (x1 - x0)) * pw;
      const sy = (y) => t + ph - ((y - y0) / (y1 - y0)) * ph;
      const xt = niceTicks(x0, x1, Math.max(3, Math.floor(pw / 90)));
      const yt = niceTicks(y0, y1, Math.max(4, Math.floor(ph / 32)));
      this.updateTicks(this.xTicks, xt.ticks, xt.step, (tk, v) => {
        const x = sx(v).toFixed(1);
        tk.line.setAttribute('x1', x); tk.line.setAttribute('x2', x);
        tk.line.setAttribute('y1', t); tk.line.setAttribute('y2', t + ph);
        tk.text.setAttribute('x', x); tk.text.setAttribute('y', t + ph + 16);
        tk.text.setAttribute('text-anchor', 'middle');
      });
      this.updateTicks(this.yTicks, yt.ticks, yt.step, (tk, v) => {
        const y = sy(v).toFixed(1);
        tk.line.setAttribute('x1', l); tk.line.setAttribute('x2', l + pw);
        tk.line.setAttribute('y1', y); tk.line.setAttribute('y2', y);
        tk.text.setAttribute('x', l - 6); tk.text.setAttribute('y', Number(y) + 4);
        tk.text.setAttribute('text-anchor', 'end');
      });
      const inside = (x) => x >= x0 && x <= x1;
      for (const bd of this.bands.values()) {
        const up = [];
        const down = [];
        bd.xs.forEach((x, i) => {
          if (finite(x) && inside(x) && finite(bd.lo[i]) && finite(bd.hi[i])) {
            up.push(`${sx(x).toFixed(1)},${sy(bd.hi[i]).toFixed(1)}`);
            down.push(`${sx(x).toFixed(1)},${sy(bd.lo[i]).toFixed(1)}`);
          }
        });
        bd.path.setAttribute('d', up.length > 1 ? `M${up.join('L')}L${down.reverse().join('L')}Z` : '');
      }
      for (const s of this.series.values()) {
        const d = s.data;
        const parts = [];
        let pen = false;
        let dots = 0;
        for (let i = 0; i < d.length; i++) {
          const x = d.x(i);
          const y = d.y(i);
          if (s.hidden || !finite(x) || !finite(y) || !inside(x)) { pen = false; continue; }
          count += 1;
          const px = sx(x).toFixed(1);
          const py = sy(y).toFixed(1);
          if (s.path) { parts.push((pen ? 'L' : 'M') + px + ' ' + py); pen = true; }
          if (s.dots) {
            let c = s.circles[dots];
            if (!c) { c = el('circle', { r: s.radius }, s.dots); s.circles.push(c); }
            c.setAttribute('cx', px); c.setAttribute('cy', py);
            c.removeAttribute('display');
            dots += 1;
          }
        }
        if (s.path) s.path.setAttribute('d', parts.join(''));
        for (let i = dots; i < s.circles.length; i++) s.circles[i].setAttribute('display', 'none');
      }
      if (count > 0) {
        this.svg.setAttribute('data-points', String(count));
        this.emptyEl.setAttribute('display', 'none');
      } else {
        this.svg.removeAttribute('data-points');
        this.emptyEl.removeAttribute('display');
      }
    }
  }

  return { Chart, RingBuffer, niceTicks, PALETTE };
})();
