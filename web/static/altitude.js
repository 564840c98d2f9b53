// Altitude page: double-loop simulation (POST /api/simulations), ADRC and PID overlaid,
// thrust, observer error, Monte Carlo envelope and the metrics table.
'use strict';
(() => {
  const { $, api, num, fmt, sig } = TL;
  const small = { height: 230 };
  const alt = new TLChart.Chart('altitude-chart', { title: 'Altitude', xLabel: 'time (s)', yLabel: 'altitude z (m)',
    empty: 'run a simulation' });
  const thrust = new TLChart.Chart('thrust-chart', { ...small, title: 'Thrust', xLabel: 'time (s)', yLabel: 'thrust (N)' });
  const obs = new TLChart.Chart('observer-chart', { ...small, title: 'Observer error', xLabel: 'time (s)', yLabel: 'observer error (m)' });
  const env = new TLChart.Chart('envelope-chart', { ...small, title: 'Monte Carlo altitude envelope', xLabel: 'time (s)',
    yLabel: 'altitude z (m)', empty: 'no Monte Carlo runs' });
  const COLORS = { adrc: '#0b63c5', pid: '#d9480f' };
  const LABELS = { adrc: 'ADRC', pid: 'PID' };

  // Gains handed over by the speed page's "send to altitude".
  try {
    const saved = JSON.parse(sessionStorage.getItem('thrustlab.speed_loop') || 'null');
    if (saved && typeof saved.omega_o === 'number') {
      $('sl-omega_o').value = saved.omega_o;
      $('sl-omega_c').value = saved.omega_c;
      $('sl-b0').value = typeof saved.b0 === 'number' ? saved.b0 : '';
      $('use-speed-loop').checked = true;
      TL.setText('gains-source', `prefilled from ${saved.source || 'the speed page'}`);
    }
  } catch (_) {
    sessionStorage.removeItem('thrustlab.speed_loop');
  }

  function request() {
    const runs = Math.round(num('mc-runs'));
    if (runs < 0 || runs > 5000) throw new Error('Monte Carlo runs must be 0…5000');
    const body = {
      scenario: $('scenario').value,
      controller: $('controller').value,
      monte_carlo: runs > 0 ? { runs, seed: Math.round(num('mc-seed')) } : null,
    };
    if ($('use-speed-loop').checked) {
      body.speed_loop = { omega_o: num('sl-omega_o'), omega_c: num('sl-omega_c') };
      if ($('sl-b0').value.trim() !== '') body.speed_loop.b0 = num('sl-b0');
    }
    return body;
  }

  const METRIC_NAMES = {
    mean_abs_error_m: 'mean |error| (m)',
    rms_error_m: 'RMS error (m)',
    max_abs_error_m: 'max |error| (m)',
    converge_time_s: 'convergence time (s)',
  };

  function metricLabel(key) {
    if (METRIC_NAMES[key]) return METRIC_NAMES[key];
    const units = [['_m', 'm'], ['_s', 's'], ['_n', 'N'], ['_pct', '%'], ['_mps', 'm/s']];
    for (const [suffix, unit] of units) {
      if (key.endsWith(suffix)) return `${key.slice(0, -suffix.length).replace(/_/g, ' ')} (${unit})`;
    }
    return key.replace(/_/g, ' ');
  }

  function showResult(result) {
    const ctrls = result.controllers || {};
    const names = Object.keys(ctrls);
    alt.clear();
    thrust.clear();
    obs.clear();
    let refDrawn = false;
    for (const name of names) {
      const s = (ctrls[name] && ctrls[name].series) || {};
      const color = COLORS[name] || undefined;
      const label = LABELS[name] || name;
      if (!refDrawn && s.ref_m) {
        alt.addSeries('reference', { color: '#5c7080', dash: '7 5' });
        alt.setData('reference', s.t_s, s.ref_m);
        refDrawn = true;
      }
      alt.addSeries(name, { color, label, width: 2.2 });
      alt.setData(name, s.t_s || [], s.z_m || []);
      thrust.addSeries(name, { color, label });
      thrust.setData(name, s.t_s || [], s.thrust_n || []);
      if ((s.observer_error_m || []).some((v) => typeof v === 'number' && Number.isFinite(v))) {
        obs.addSeries(name, { color, label });
        obs.setData(name, s.t_s || [], s.observer_error_m);
      }
    }
    // Metrics: one row per metric, one column per controller.
    const table = $('sim-metrics');
    const headRow = table.tHead.rows[0];
    headRow.replaceChildren();
    for (const h of ['metric', ...names.map((n) => LABELS[n] || n)]) {
      const th = document.createElement('th');
      th.textContent = h;
      headRow.appendChild(th);
    }
    const keys = [];
    for (const n of names) for (const k of Object.keys((ctrls[n] && ctrls[n].metrics) || {})) if (!keys.includes(k)) keys.push(k);
    const body = table.tBodies[0];
    body.replaceChildren();
    for (const k of keys) {
      const tr = body.insertRow();
      const th = document.createElement('th');
      th.textContent = metricLabel(k);
      th.dataset.metric = k;
      tr.appendChild(th);
      for (const n of names) {
        const v = ctrls[n].metrics[k];
        const td = tr.insertCell();
        td.dataset.controller = n;
        td.dataset.metric = k;
        td.textContent = typeof v === 'number' ? sig(v) : v == null ? 'not reached' : String(v);
      }
    }
    showMonteCarlo(result.monte_carlo);
  }

  function showMonteCarlo(mc) {
    env.clear();
    if (!mc) {
      TL.setText('mc-summary', 'No Monte Carlo runs (set runs > 0).');
      return;
    }
    // Per controller when the server splits them, else the one summary at the top level.
    const per = mc.controllers && typeof mc.controllers === 'object' ? Object.entries(mc.controllers) : [['', mc]];
    const lines = [];
    for (const [name, c] of per) {
      const e = (c && c.envelope) || {};
      const color = COLORS[name] || '#0b63c5';
      const label = LABELS[name] || name;
      env.setBand(`${label} p5–p95`.trim(), e.t_s || [], e.p5_m || [], e.p95_m || [], { color });
      env.addSeries(`${name}-median`, { color, label: `${label} median`.trim() });
      env.setData(`${name}-median`, e.t_s || [], e.p50_m || []);
      const parts = [];
      if (typeof c.converged_fraction === 'number') parts.push(`converged ${fmt(c.converged_fraction * 100, 1)} %`);
      for (const [k, v] of Object.entries(c.percentiles || {})) {
        if (typeof v === 'number') parts.push(`${metricLabel(k)} ${sig(v)}`);
        else if (v && typeof v === 'object') {
          parts.push(`${metricLabel(k)}: ${['p5', 'p50', 'p95'].filter((p) => typeof v[p] === 'number').map((p) => `${p} ${sig(v[p])}`).join(', ')}`);
        }
      }
      lines.push(`${label ? label + ': ' : ''}${parts.join(' · ')}`);
    }
    const box = $('mc-summary');
    box.replaceChildren();
    const head = document.createElement('div');
    head.textContent = `${mc.runs || ''} runs${mc.seed != null ? `, seed ${mc.seed}` : ''}`;
    box.appendChild(head);
    for (const line of lines) {
      const div = document.createElement('div');
      div.textContent = line;
      box.appendChild(div);
    }
  }

  $('sim-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    let body;
    try {
      body = request();
    } catch (err) {
      TL.showError(err, 'sim-status');
      return;
    }
    $('run-sim').disabled = true;
    $('sim-progress').value = 0;
    TL.setText('sim-status', 'starting…');
    try {
      const started = await api('POST', '/api/simulations', body);
      TL.clearError('sim-status');
      const final = await TL.watchJob('/api/simulations', started.id, (j) => {
        $('sim-progress').value = typeof j.progress === 'number' ? j.progress : 0;
        TL.setText('sim-status', `simulation ${j.id}: ${j.status}${typeof j.progress === 'number' ? ` (${fmt(j.progress * 100, 0)} %)` : ''}`);
      });
      if (final.status !== 'done' || !final.result) {
        throw new Error(`simulation ${final.status}: ${final.message || 'no result'}`);
      }
      $('sim-progress').value = 1;
      TL.setText('sim-status', `simulation ${final.id}: done`);
      showResult(final.result);
    } catch (err) {
      TL.showError(err, 'sim-status');
    } finally {
      $('run-sim').disabled = false;
    }
  });
})();
