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

  // Names of the simulation's figures of merit (control/src/scenario.rs `Metrics`), with units.
  const METRIC_NAMES = {
    mean_abs_error_m: 'mean |z − r| (m)',
    mean_error_m: 'mean z − r (m)',
    rms_error_m: 'RMS z − r (m)',
    max_abs_error_m: 'max |z − r| after the first disturbance (m)',
    converge_time_s: 'convergence time (s)',
    recovery_time_s: 'recovery time (s)',
    iae_m_s: 'IAE ∫|e| dt (m·s)',
    itae_m_s2: 'ITAE ∫t|e| dt (m·s²)',
    control_effort_n_s: 'control effort ∫|F_ref| dt (N·s)',
    total_variation_n: 'thrust demand total variation (N)',
    energy_j: 'electrical energy (J)',
    saturation_time_s: 'time at a voltage limit (s)',
    observer_altitude_rms_m: 'observer RMS ẑ − z (m)',
    observer_disturbance_rms_m_s2: 'observer RMS f̂ − f (m/s²)',
    observer_disturbance_final_m_s2: 'observer final |f̂ − f| (m/s²)',
    diverged: 'diverged',
  };
  // Metrics whose null means "never happened" rather than "does not apply".
  const NULL_MEANS_NOT_REACHED = new Set(['converge_time_s', 'recovery_time_s']);

  function metricLabel(key) {
    if (METRIC_NAMES[key]) return METRIC_NAMES[key];
    const units = [['_m_s2', 'm/s²'], ['_m_s', 'm·s'], ['_n_s', 'N·s'], ['_m', 'm'], ['_s', 's'], ['_n', 'N'], ['_j', 'J'], ['_pct', '%']];
    for (const [suffix, unit] of units) {
      if (key.endsWith(suffix)) return `${key.slice(0, -suffix.length).replace(/_/g, ' ')} (${unit})`;
    }
    return key.replace(/_/g, ' ');
  }

  function metricValue(key, v) {
    if (typeof v === 'number') return sig(v);
    if (typeof v === 'boolean') return v ? 'yes' : 'no';
    if (v == null) return NULL_MEANS_NOT_REACHED.has(key) ? 'not reached' : 'n/a';
    return String(v);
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
        td.textContent = metricValue(k, v);
      }
    }
    showMonteCarlo(result.monte_carlo);
  }

  function showMonteCarlo(mc) {
    env.clear();
    const box = $('mc-summary');
    const table = $('mc-table');
    table.hidden = true;
    if (!mc) {
      box.textContent = 'No Monte Carlo runs (set runs > 0).';
      return;
    }
    // Per controller when the server splits them, else the one summary at the top level.
    const per = mc.controllers && typeof mc.controllers === 'object' ? Object.entries(mc.controllers) : [['', mc]];
    const head = table.tHead.rows[0];
    head.replaceChildren();
    for (const h of ['metric: p50 [p5, p95]', ...per.map(([n]) => LABELS[n] || n || 'all')]) {
      const th = document.createElement('th');
      th.textContent = h;
      head.appendChild(th);
    }
    const body = table.tBodies[0];
    body.replaceChildren();
    const converged = [];
    const keys = [];
    for (const [name, c] of per) {
      const e = (c && c.envelope) || {};
      const color = COLORS[name] || '#0b63c5';
      const label = LABELS[name] || name;
      env.setBand(`${label} 5–95 %`.trim(), e.t_s || [], e.p5_m || [], e.p95_m || [], { color });
      env.addSeries(`${name}-median`, { color, label: `${label} median`.trim() });
      env.setData(`${name}-median`, e.t_s || [], e.p50_m || []);
      if (typeof c.converged_fraction === 'number') converged.push(`${label || 'all'} ${fmt(c.converged_fraction * 100, 1)} %`);
      for (const k of Object.keys(c.percentiles || {})) if (!keys.includes(k)) keys.push(k);
    }
    for (const k of keys) {
      const tr = body.insertRow();
      const th = document.createElement('th');
      th.textContent = metricLabel(k);
      tr.appendChild(th);
      for (const [, c] of per) {
        const v = (c.percentiles || {})[k];
        tr.insertCell().textContent = v && typeof v === 'object'
          ? `${sig(v.p50)} [${sig(v.p5)}, ${sig(v.p95)}]`
          : metricValue(k, v);
      }
    }
    table.hidden = keys.length === 0;
    box.textContent = `${mc.runs || ''} runs${mc.seed != null ? `, seed ${mc.seed}` : ''} (k_t, k_q ±20 %); converged: ${converged.join(', ') || '–'}`;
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
    TL.setText('sim-status', 'starting…');
    try {
      const started = await api('POST', '/api/simulations', body);
      TL.clearError('sim-status');
      await follow(started.id);
    } catch (err) {
      TL.showError(err, 'sim-status');
      $('run-sim').disabled = false;
    }
  });

  /** Follows simulation `id` to its end and shows the result. */
  async function follow(id) {
    $('run-sim').disabled = true;
    $('sim-progress').value = 0;
    running = id;
    $('cancel-sim').disabled = false;
    try {
      const final = await TL.watchJob('/api/simulations', id, (j) => {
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
      running = null;
      $('run-sim').disabled = false;
      $('cancel-sim').disabled = true;
    }
  }

  let running = null;
  $('cancel-sim').addEventListener('click', async () => {
    if (!running) return;
    try {
      await api('DELETE', `/api/simulations/${encodeURIComponent(running)}`);
    } catch (err) {
      TL.showError(err);
    }
  });

  TL.liveJob('simulation').then((id) => { if (id) follow(id); });
})();
