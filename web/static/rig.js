// Rig page: live telemetry plots and readouts from /api/stream, manual duty, mount, tare,
// and the safety limits in force (tightened here, never loosened).
'use strict';
(() => {
  const { $, setText, fmt, thrust } = TL;
  const CAPACITY = 50 * 60; // one minute at the default 50 Hz; the visible window is shorter
  const windowS = () => Number($('window-s').value) || 10;
  const charts = [
    ['telemetry-chart', 'Thrust', () => thrust.label(), 'thrust', (t) => thrust.of(t.thrust_n)],
    ['speed-live-chart', 'Speed', () => 'speed (r/min)', 'speed', (t) => t.speed_rpm],
    ['current-live-chart', 'Battery current', () => 'battery current (A)', 'current', (t) => t.battery_current_a],
    ['voltage-live-chart', 'Battery voltage', () => 'battery voltage (V)', 'voltage', (t) => t.voltage_v],
  ].map(([id, title, yLabel, series, pick]) => {
    const chart = new TLChart.Chart(id, { title, xLabel: 'time (s)', yLabel: yLabel(), xWindow: windowS(), height: 240,
      empty: 'waiting for telemetry…' });
    chart.addSeries(series, { capacity: CAPACITY });
    return { chart, series, pick, yLabel };
  });

  // The thrust plot keeps its minute of history in the new unit.
  let unitShown = thrust.unit();
  TL.on('units', (u) => {
    const k = thrust.newtons(unitShown) / thrust.newtons(u);
    unitShown = u;
    const c = charts[0];
    c.chart.mapY(c.series, (y) => y * k);
    c.chart.setLabels({ yLabel: c.yLabel() });
  });

  $('window-s').addEventListener('change', () => {
    for (const c of charts) { c.chart.opts.xWindow = windowS(); c.chart.schedule(); }
  });
  TL.remember('rig-toolbar', 'rig');

  // Achieved telemetry rate over the last second.
  const arrivals = [];
  let lastReadout = 0;
  TL.on('telemetry', (t) => {
    const now = performance.now();
    arrivals.push(now);
    while (arrivals.length && arrivals[0] < now - 1000) arrivals.shift();
    if (!$('pause').checked && typeof t.t_s === 'number') {
      for (const c of charts) {
        const v = c.pick(t);
        if (typeof v === 'number') c.chart.push(c.series, t.t_s, v);
      }
    }
    // Readouts at 10 Hz are readable; 50 Hz just flickers.
    if (now - lastReadout < 100) return;
    lastReadout = now;
    setText('thrust-value', thrust.fmt(t.thrust_n));
    setText('torque-value', fmt(t.torque_nm, 3));
    setText('speed-value', fmt(t.speed_rpm, 0));
    setText('current-value', fmt(t.battery_current_a, 2));
    setText('motor-current-value', fmt(t.motor_current_a, 2));
    setText('voltage-value', fmt(t.voltage_v, 2));
    setText('temperature-value', fmt(t.temperature_c, 1));
    setText('duty-value', typeof t.duty === 'number' ? fmt(t.duty * 100, 1) : '–');
    setText('rate-value', String(arrivals.length));
  });

  // Manual duty (armed, no job running); the server checks both and says why not.
  async function setDuty(duty) {
    try {
      await TL.api('POST', '/api/rig/duty', { duty });
      TL.clearError();
    } catch (e) {
      TL.showError(e);
    }
  }
  $('duty-form').addEventListener('submit', (e) => {
    e.preventDefault();
    let pct;
    try {
      pct = TL.num('duty-input');
    } catch (err) {
      TL.showError(err);
      return;
    }
    if (pct < 0 || pct > 100) {
      TL.showError(new Error('manual duty must be 0…100 %'));
      return;
    }
    setDuty(pct / 100);
  });
  $('zero-duty').addEventListener('click', () => {
    $('duty-input').value = '0';
    setDuty(0);
  });

  // The mounted propeller; on the virtual rig another preset (with its motor) can be
  // mounted while the motor is at rest.
  function showMounted(rig) {
    if (!rig || typeof rig.prop !== 'string') return;
    const where = rig.virtual ? 'virtual rig' : 'hardware, mounted by hand';
    $('mounted-note').textContent = `mounted: ${rig.prop} (${where})`;
    $('mount-form').hidden = !rig.virtual;
    if (rig.virtual) $('mount-prop').value = rig.prop;
  }
  TL.api('GET', '/api/rig').then(showMounted, () => {});
  $('mount-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    try {
      showMounted(await TL.api('POST', '/api/rig/mount', { prop: $('mount-prop').value }));
      TL.clearError();
      $('limits-status').dataset.kept = '';
      loadLimits();
    } catch (err) {
      TL.showError(err);
    }
  });

  $('tare').addEventListener('click', async () => {
    try {
      await TL.api('POST', '/api/rig/tare', {});
      TL.clearError();
    } catch (e) {
      TL.showError(e);
    }
  });

  // --- limits ------------------------------------------------------------------------------
  let limits = null;

  /** Shows the limits (GET/POST /api/rig/limits); typed values are kept. */
  function showLimits(v) {
    limits = v;
    const body = $('limits-table').tBodies[0];
    if (body.querySelectorAll('input').length !== v.fields.length) {
      body.replaceChildren();
      for (const f of v.fields) {
        const tr = body.insertRow();
        tr.dataset.field = f.field;
        tr.insertCell().textContent = f.name;
        tr.insertCell().className = 'in-force';
        tr.insertCell().className = 'bench';
        tr.insertCell().textContent = f.unit;
        const input = document.createElement('input');
        input.type = 'number';
        input.step = 'any';
        input.id = `limit-${f.field}`;
        input.dataset.remember = 'no';
        // The server's message names the limit and its unit itself.
        input.dataset.label = '';
        input.setAttribute('aria-label', `new ${f.name} limit (${f.unit})`);
        if (f.lower_bound) input.min = String(f.bench);
        else { input.max = String(f.bench); input.min = '0'; }
        tr.insertCell().appendChild(input);
      }
    }
    for (const f of v.fields) {
      const tr = body.querySelector(`tr[data-field="${f.field}"]`);
      const tighter = f.value !== f.bench;
      tr.querySelector('.in-force').textContent = TL.sig(f.value);
      tr.querySelector('.in-force').classList.toggle('tightened', tighter);
      tr.querySelector('.bench').textContent = TL.sig(f.bench);
      const input = tr.querySelector('input');
      input.placeholder = f.lower_bound ? `≥ ${TL.sig(f.bench)}` : `≤ ${TL.sig(f.bench)}`;
      input.disabled = !v.editable;
    }
    $('apply-limits').disabled = !v.editable;
    $('bench-limits').disabled = !v.editable || v.fields.every((f) => f.value === f.bench);
    if (!v.editable) setText('limits-status', `Limits cannot change now: ${v.why_not}.`);
    else if ($('limits-status').dataset.kept !== 'yes') setText('limits-status', '');
  }

  async function loadLimits() {
    try {
      showLimits(await TL.api('GET', '/api/rig/limits'));
    } catch (e) {
      setText('limits-status', e.message);
    }
  }

  async function postLimits(body, done) {
    for (const i of $('limits-table').querySelectorAll('input')) i.classList.remove('field-error');
    try {
      const v = await TL.api('POST', '/api/rig/limits', body);
      TL.clearError('limits-status');
      $('limits-status').dataset.kept = 'yes';
      setText('limits-status', done);
      for (const i of $('limits-table').querySelectorAll('input')) i.value = '';
      showLimits(v);
    } catch (e) {
      TL.showError(e, 'limits-status');
      const input = e.field && $(`limit-${e.field}`);
      if (input) input.focus();
    }
  }

  $('limits-form').addEventListener('submit', (e) => {
    e.preventDefault();
    if (!limits) return;
    const body = {};
    for (const f of limits.fields) {
      const input = $(`limit-${f.field}`);
      if (input.value.trim() === '') continue;
      const v = Number(input.value);
      if (!Number.isFinite(v)) {
        TL.showError(new Error(`"${f.name}" must be a number (${f.unit})`), 'limits-status');
        return;
      }
      body[f.field] = v;
    }
    if (Object.keys(body).length === 0) {
      setText('limits-status', 'Type a new value next to the limits to tighten.');
      return;
    }
    const names = limits.fields.filter((f) => f.field in body).map((f) => `${f.name} ${TL.sig(body[f.field])} ${f.unit}`);
    postLimits(body, `Applied: ${names.join(', ')}.`);
  });
  $('bench-limits').addEventListener('click', () => {
    if (limits) postLimits({ ...limits.bench_limits }, 'Back to this bench\'s own limits.');
  });
  loadLimits();
  setInterval(loadLimits, 3000);
})();
