// Speed-loop page: ADRC/PID step tests (POST /api/speed-tests), response plots, metrics,
// overlay of earlier tests (rebuilt from the server's runs after a reload; which ones are
// overlaid, and the form, are remembered by the browser), the current identified motor,
// and "send to altitude" (gains handed over in sessionStorage).
'use strict';
(() => {
  const { $, api, num, fmt } = TL;
  const small = { height: 220 };
  const speed = new TLChart.Chart('speed-chart', { title: 'Speed and reference', xLabel: 'time (s)', yLabel: 'speed (r/min)',
    empty: 'run a step test' });
  const duty = new TLChart.Chart('duty-chart', { ...small, title: 'Duty', xLabel: 'time (s)', yLabel: 'duty (%)', yZero: true });
  const volt = new TLChart.Chart('voltage-chart', { ...small, title: 'Supply and armature voltage', xLabel: 'time (s)', yLabel: 'voltage (V)', yZero: true });
  const dist = new TLChart.Chart('disturbance-chart', { ...small, title: 'Disturbance estimate f̂', xLabel: 'time (s)', yLabel: 'f̂ (rad/s²)' });
  const history = [];
  let current = null;

  function showKind() {
    const adrc = $('controller-kind').value === 'adrc';
    $('adrc-fields').disabled = !adrc;
    $('pid-fields').disabled = adrc;
    $('adrc-fields').classList.toggle('inactive', !adrc);
    $('pid-fields').classList.toggle('inactive', adrc);
  }
  $('controller-kind').addEventListener('change', showKind);
  showKind();
  TL.remember('speed-form', 'speed');

  /** An optional number field: null when empty (the server then uses the rig's default). */
  function optNum(id) {
    return $(id).value.trim() === '' ? null : num(id);
  }

  function request() {
    const body = {
      controller: $('controller-kind').value,
      adrc: { omega_o: num('omega_o'), omega_c: num('omega_c'), b0: optNum('b0'), order: Number($('order').value) },
      pid: { kp: optNum('kp'), ki: optNum('ki'), kd: optNum('kd') },
      step: { from_rpm: num('from_rpm'), to_rpm: num('to_rpm'), hold_s: num('hold_s'), pre_s: num('pre_s') },
    };
    const rate = optNum('rate_hz');
    if (rate !== null) body.rate_hz = rate;
    return body;
  }

  /** The default b0 last shown (for "send to altitude" before any test ran). */
  let defaultB0 = null;

  /** Shows the default b0 (GET /api/speed-tests/defaults or a result) and where it came from. */
  function showDefaultB0(d) {
    if (!d || typeof d.b0 !== 'number') return;
    defaultB0 = d.b0;
    const from = d.b0_source === 'identified' ? `identified parameters ${d.b0_params_id || ''}`.trim() : 'rig preset';
    $('b0').placeholder = `default ${TL.sig(d.b0)} (${d.b0_source || 'rig preset'})`;
    TL.setText('b0-default', `default b₀ = ${TL.sig(d.b0)} (rad/s²)/V from the ${from}${d.b0_note ? ` – ${d.b0_note}` : ''}`);
  }

  /** The bench's defaults: the step inside its speed range, the PID gains from its b0. */
  function showBenchDefaults(d) {
    if (d.step) {
      for (const id of ['from_rpm', 'to_rpm']) {
        const el = $(id);
        // Only a field the user has not changed (now or before a reload) follows the bench.
        if (el.dataset.touched !== 'yes' && el.dataset.restored !== 'yes') el.value = String(d.step[id]);
        el.max = String(Math.floor(d.max_rpm || 1e6));
      }
    }
    if (d.pid) {
      $('kp').placeholder = `default ${TL.sig(d.pid.kp)}`;
      $('ki').placeholder = `default ${TL.sig(d.pid.ki)}`;
    }
    if (typeof d.max_rpm === 'number') {
      TL.setText('step-range', `this bench: 0…${Math.floor(d.max_rpm)} r/min; the duty moves at most ${TL.sig(100 * (d.max_slew_per_s || 0.5))} %/s`);
    }
  }
  for (const id of ['from_rpm', 'to_rpm']) {
    $(id).addEventListener('input', () => { $(id).dataset.touched = 'yes'; });
  }

  async function loadDefaults() {
    try {
      const d = await api('GET', '/api/speed-tests/defaults');
      showDefaultB0(d);
      showBenchDefaults(d);
    } catch (err) {
      TL.setText('b0-default', `default b₀ unknown: ${err.message}`);
    }
  }
  loadDefaults();

  function gainsText(test) {
    const g = test.result.gains || test.request[test.request.controller] || {};
    return Object.entries(g).filter(([, v]) => typeof v === 'number').map(([k, v]) => `${k}=${TL.sig(v, 3)}`).join(' ');
  }

  function drawSpeed() {
    speed.clear();
    for (const h of history) {
      if (h === current || !h.shown) continue;
      speed.addSeries(`test ${h.n}`, { dash: '5 4', width: 1.5, color: TLChart.PALETTE[1 + (h.n % 6)], label: `#${h.n} ${h.request.controller}` });
      speed.setData(`test ${h.n}`, h.result.t_s, h.result.speed_rpm);
    }
    if (!current) return;
    const r = current.result;
    speed.addSeries('reference', { color: '#5c7080', dash: '7 5', label: 'reference' });
    speed.setData('reference', r.t_s, r.ref_rpm);
    speed.addSeries('speed', { color: '#0b63c5', width: 2.5, label: `speed #${current.n}` });
    speed.setData('speed', r.t_s, r.speed_rpm);
  }

  function showResult(test) {
    const r = test.result;
    current = test;
    drawSpeed();
    duty.clear();
    duty.addSeries('duty', { color: '#2b8a3e' });
    duty.setData('duty', r.t_s, (r.duty || []).map((d) => d * 100));
    volt.clear();
    // The armature sees the duty times the supply (an ideal bridge).
    const supply = r.voltage_v || [];
    volt.addSeries('supply', { color: '#5c7080', dash: '5 4' });
    volt.setData('supply', r.t_s, supply);
    volt.addSeries('armature', { color: '#7048e8', label: 'armature (duty × supply)' });
    volt.setData('armature', r.t_s, supply.map((v, i) => v * ((r.duty || [])[i] ?? NaN)));
    dist.clear();
    dist.addSeries('disturbance', { color: '#d9480f' });
    dist.setData('disturbance', r.t_s, r.disturbance || []);
    if (typeof r.b0_default === 'number') {
      showDefaultB0({ b0: r.b0_default, b0_source: r.b0_default_source, b0_params_id: r.b0_params_id, b0_note: r.b0_note });
    }
    const m = r.metrics || {};
    $('rise-time').textContent = m.rise_time_s == null ? 'not reached' : fmt(m.rise_time_s, 3);
    $('settling-time').textContent = m.settling_time_s == null ? 'not settled' : fmt(m.settling_time_s, 3);
    $('overshoot').textContent = fmt(m.overshoot_pct, 1);
    $('iae').textContent = fmt(m.iae_rpm_s, 1);
    $('achieved-rate').textContent = fmt(r.rate_hz, 1);
    $('jitter').textContent = fmt(r.jitter_ms, 3);
    $('sample-age').textContent = fmt(r.sample_age_mean_ms, 2);
    $('stale-cycles').textContent = typeof r.stale_cycles === 'number' ? `${r.stale_cycles} of ${r.cycles}` : '–';
    TL.setText('link-advice', r.link_advice || '');
    renderHistory();
  }

  function renderHistory() {
    const body = $('history').tBodies[0];
    body.replaceChildren();
    for (const h of [...history].reverse()) {
      const tr = body.insertRow();
      const td = tr.insertCell();
      const box = document.createElement('input');
      box.type = 'checkbox';
      box.checked = h === current || h.shown;
      box.disabled = h === current;
      box.setAttribute('aria-label', `overlay test ${h.n}`);
      box.addEventListener('change', () => {
        h.shown = box.checked;
        TL.memory.set('speed_overlays', history.filter((x) => x.shown && x.id).map((x) => x.id));
        drawSpeed();
      });
      td.appendChild(box);
      const m = h.result.metrics || {};
      const step = h.request.step;
      for (const v of [`${h.n}`, h.request.controller, gainsText(h), `${fmt(step.from_rpm, 0)} → ${fmt(step.to_rpm, 0)}`,
        fmt(m.rise_time_s, 3), fmt(m.overshoot_pct, 1), fmt(m.iae_rpm_s, 1)]) {
        tr.insertCell().textContent = v;
      }
    }
  }

  $('speed-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    let body;
    try {
      body = request();
      if (!(body.step.hold_s > 0 && body.step.pre_s >= 0 && body.step.pre_s + body.step.hold_s <= 30)) {
        throw new Error('spin-up + hold must be at most 30 s, with hold > 0');
      }
    } catch (err) {
      TL.showError(err, 'speed-status');
      return;
    }
    $('run-step').disabled = true;
    try {
      const started = await api('POST', '/api/speed-tests', body);
      TL.clearError('speed-status');
      await follow(started.id, body);
    } catch (err) {
      TL.showError(err, 'speed-status');
      $('run-step').disabled = false;
    }
  });

  /** Follows speed test `id` (asked for with `body`) to its end and shows the result. */
  async function follow(id, body) {
    $('run-step').disabled = true;
    $('speed-progress').value = 0;
    running = id;
    $('cancel-step').disabled = false;
    try {
      const final = await TL.watchJob('/api/speed-tests', id, (j) => {
        $('speed-progress').value = typeof j.progress === 'number' ? j.progress : 0;
        TL.setText('speed-status', `test ${j.id}: ${j.status}${j.message ? ' – ' + j.message : ''}`);
      });
      if (final.status !== 'done' || !final.result) {
        throw new Error(`speed test ${final.status}: ${final.message || TL.outcomeText(final.result && final.result.outcome) || 'no result'}`);
      }
      $('speed-progress').value = 1;
      const r = final.result;
      // After a reload only the server knows what was asked: rebuild it from the result.
      const request = body || {
        controller: (r.gains && r.gains.controller) || 'adrc',
        adrc: r.gains || {},
        pid: r.gains || {},
        step: r.step || {},
      };
      const runId = r.run_id || id;
      let test = history.find((h) => h.id === runId);
      if (!test) {
        test = { id: runId, n: (history.length ? history[history.length - 1].n : 0) + 1, request, result: r, shown: false };
        history.push(test);
      }
      TL.setText('speed-status', `test #${test.n} ${TL.outcomeText(r.outcome) || 'done'}`);
      showResult(test);
    } catch (err) {
      TL.showError(err, 'speed-status');
    } finally {
      running = null;
      $('run-step').disabled = false;
      $('cancel-step').disabled = true;
    }
  }

  let running = null;
  $('cancel-step').addEventListener('click', async () => {
    if (!running) return;
    try {
      await api('POST', `/api/speed-tests/${encodeURIComponent(running)}/cancel`);
    } catch (err) {
      TL.showError(err);
    }
  });

  /**
   * The earlier tests, from the server (every test is a stored run): the newest
   * HISTORY_MAX, numbered in the order of all of them, those remembered as overlaid shown,
   * the newest as the current one.
   */
  const HISTORY_MAX = 12;
  async function loadHistory() {
    let runs;
    try {
      runs = ((await api('GET', '/api/runs')) || []).filter((r) => r.kind === 'speed_test')
        .sort((a, b) => String(a.created).localeCompare(String(b.created)) || String(a.id).localeCompare(String(b.id)));
    } catch (e) {
      TL.showError(e, 'speed-status');
      return;
    }
    const overlaid = new Set(TL.memory.get('speed_overlays', []));
    const first = Math.max(0, runs.length - HISTORY_MAX);
    const loaded = [];
    for (let i = first; i < runs.length; i++) {
      try {
        const job = await api('GET', `/api/speed-tests/${encodeURIComponent(runs[i].id)}`);
        const r = job.result;
        if (!r || !Array.isArray(r.t_s)) continue;
        const request = { controller: (r.gains && r.gains.controller) || 'adrc', step: r.step || {} };
        loaded.push({ id: runs[i].id, n: i + 1, request, result: r, shown: overlaid.has(runs[i].id) });
      } catch (_) {
        // A test that cannot be read is left out.
      }
    }
    // A test followed meanwhile (started before the reload) is already there.
    const known = new Set(history.map((h) => h.id));
    history.unshift(...loaded.filter((h) => !known.has(h.id)));
    history.sort((a, b) => a.n - b.n);
    if (!current && history.length) {
      const last = history[history.length - 1];
      TL.setText('speed-status', `showing test #${last.n}, the newest stored (${runs.length} in all)`);
      showResult(last);
    } else {
      renderHistory();
      drawSpeed();
    }
  }

  /** The current identified parameters (kept across restarts) for the mounted propeller. */
  async function showParams() {
    let file;
    let rig;
    try {
      [file, rig] = await Promise.all([api('GET', '/api/params/latest'), api('GET', '/api/rig')]);
    } catch (e) {
      TL.setText('speed-params', e.status === 404 ? 'No identified parameters yet: the rig preset\'s motor is used.' : e.message);
      return;
    }
    const p = (file.propellers || {})[rig.prop];
    const m = p && p.motor;
    const v = (e) => (e && typeof e.value === 'number' ? TL.sig(e.value) : '–');
    TL.setText('speed-params', !p ? `Identified parameters ${file.id} hold no ${rig.prop}: the rig preset's motor is used.`
      : `Identified parameters ${file.id} (${new Date(file.created).toLocaleString()}), ${rig.prop}: `
        + `K_t = ${v(m && m.k_t_nm_per_a)} N·m/A, R_a = ${v(m && m.r_a_ohm)} Ω, J = ${v(m && m.j_kg_m2)} kg·m²`);
  }
  showParams();

  TL.liveJob('speed_test').then((id) => { if (id) follow(id, null); }).finally(loadHistory);

  $('send-to-altitude').addEventListener('click', () => {
    let gains;
    try {
      gains = { omega_o: num('omega_o'), omega_c: num('omega_c'), b0: optNum('b0') };
      // The simulation needs b0: without one typed in, take the one the last test ran with,
      // else the default shown on the page.
      if (gains.b0 === null) gains.b0 = current?.result.gains?.b0 ?? current?.result.b0_default ?? defaultB0;
      if (gains.b0 === null) throw new Error('b₀ is not known yet: type one in, or wait for the defaults to load');
    } catch (err) {
      TL.showError(err, 'speed-status');
      return;
    }
    const source = current && current.request.controller === 'adrc' ? `speed test #${current.n}` : 'the speed page';
    sessionStorage.setItem('thrustlab.speed_loop', JSON.stringify({ ...gains, source }));
    window.location.href = '/altitude';
  });
})();
