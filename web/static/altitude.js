// Altitude page: double-loop simulation (POST /api/simulations), ADRC and PID overlaid,
// thrust, observer error, Monte Carlo envelope and the metrics table.
'use strict';
(() => {
  const { $, api, num, fmt, sig, thrust: unit } = TL;
  const small = { height: 230 };
  const alt = new TLChart.Chart('altitude-chart', { title: 'Altitude', xLabel: 'time (s)', yLabel: 'altitude z (m)',
    empty: 'run a simulation' });
  const thrust = new TLChart.Chart('thrust-chart', { ...small, title: 'Thrust', xLabel: 'time (s)', yLabel: unit.label() });
  const obs = new TLChart.Chart('observer-chart', { ...small, title: 'Observer error', xLabel: 'time (s)', yLabel: 'observer error (m)' });
  const env = new TLChart.Chart('envelope-chart', { ...small, title: 'Monte Carlo altitude envelope', xLabel: 'time (s)',
    yLabel: 'altitude z (m)', empty: 'no Monte Carlo runs' });
  const COLORS = { adrc: '#0b63c5', pid: '#d9480f' };
  const LABELS = { adrc: 'ADRC', pid: 'PID' };

  // The form as the user left it; gains handed over by the speed page's "send to altitude"
  // take precedence.
  TL.remember('sim-form', 'altitude');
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
    if (runs < 0 || runs > 2000) throw new Error('Monte Carlo runs must be 0…2000');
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

  // The built-in scenarios (GET /api/scenarios): the windows the metrics are taken over.
  let scenarios = {};
  api('GET', '/api/scenarios').then((list) => {
    for (const sc of list || []) scenarios[sc.name] = sc;
    showWindows();
    if (lastResult) showResult(lastResult);
  }, (e) => TL.setText('sim-windows', `The scenarios' windows are not known: ${e.message}`));

  /** When the first disturbance (gust or constant wind) starts, s, if there is one. */
  function disturbanceStart(sc) {
    const w = (sc && sc.wind) || {};
    const starts = [...(w.gusts || []).map((g) => g.start_s), ...(w.constant || []).map((c) => c.start_s)]
      .filter((t) => typeof t === 'number');
    return starts.length ? Math.min(...starts) : null;
  }

  /** The averaging window and the band of scenario `name`, in words, beside the metrics. */
  function showWindows() {
    const sc = scenarios[$('scenario').value];
    if (!sc) return;
    const [a, b] = sc.stable_stage_s;
    const d = disturbanceStart(sc);
    TL.setText('sim-windows', `${sc.name}: the mean, RMS and observer errors are averaged over the stable stage ${fmt(a, 0)}–${fmt(b, 0)} s; `
      + `convergence time is when |z − r| last left the ±${sig(sc.band_m)} m band (and stayed inside to the end)`
      + `${d === null ? '' : `; the maximum error and the recovery time count from the first disturbance at ${fmt(d, 0)} s`}.`);
  }
  $('scenario').addEventListener('change', showWindows);

  /** Names of the simulation's figures of merit (control/src/scenario.rs `Metrics`), with units and windows. */
  function metricNames(sc) {
    const stage = sc ? ` over ${fmt(sc.stable_stage_s[0], 0)}–${fmt(sc.stable_stage_s[1], 0)} s` : ' over the stable stage';
    const band = sc ? `±${sig(sc.band_m)} m` : 'the band';
    const d = disturbanceStart(sc);
    const from = d === null ? 'from the stable stage' : `from the first disturbance (${fmt(d, 0)} s)`;
    return {
      mean_abs_error_m: `mean |z − r|${stage} (m)`,
      mean_error_m: `mean z − r${stage} (m)`,
      rms_error_m: `RMS z − r${stage} (m)`,
      max_abs_error_m: `max |z − r| ${from} (m)`,
      converge_time_s: `convergence time: |z − r| within ${band} from then on (s)`,
      recovery_time_s: `recovery time: ${from} until within ${band} (s)`,
      iae_m_s: 'IAE ∫|e| dt, whole run (m·s)',
      itae_m_s2: 'ITAE ∫t|e| dt, whole run (m·s²)',
      control_effort_n_s: 'control effort ∫|F_ref| dt (N·s)',
      total_variation_n: 'thrust demand total variation (N)',
      energy_j: 'electrical energy (J)',
      saturation_time_s: 'time at a voltage limit (s)',
      observer_altitude_rms_m: `observer RMS ẑ − z${stage} (m)`,
      observer_disturbance_rms_m_s2: `observer RMS f̂ − f${stage} (m/s²)`,
      observer_disturbance_final_m_s2: 'observer |f̂ − f| at the end (m/s²)',
      diverged: 'diverged',
    };
  }
  let METRIC_NAMES = metricNames(null);
  // Metrics whose null means "never happened" rather than "does not apply".
  const NULL_MEANS_NOT_REACHED = new Set(['converge_time_s', 'recovery_time_s']);

  function metricLabel(key) {
    if (METRIC_NAMES[key]) return METRIC_NAMES[key];
    const units = [['_m_s2', 'm/s²'], ['_m_s', 'm·s'], ['_n_s', 'N·s'], ['_m', 'm'], ['_s', 's'], ['_n', 'N'], ['_j', 'J'], ['_pct', '%']];
    for (const [suffix, u] of units) {
      if (key.endsWith(suffix)) return `${key.slice(0, -suffix.length).replace(/_/g, ' ')} (${u})`;
    }
    return key.replace(/_/g, ' ');
  }

  function metricValue(key, v) {
    if (typeof v === 'number') return sig(v);
    if (typeof v === 'boolean') return v ? 'yes' : 'no';
    if (v == null) return NULL_MEANS_NOT_REACHED.has(key) ? 'not reached' : 'n/a';
    return String(v);
  }

  let lastResult = null;
  function showResult(result) {
    lastResult = result;
    METRIC_NAMES = metricNames(scenarios[result.scenario]);
    thrust.setLabels({ yLabel: unit.label() });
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
      thrust.setData(name, s.t_s || [], (s.thrust_n || []).map((n) => unit.of(n)));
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
    // One summary per controller (`monte_carlo.controllers` of the SimulationReport).
    const per = Object.entries(mc.controllers);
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
      await api('POST', `/api/simulations/${encodeURIComponent(running)}/cancel`);
    } catch (err) {
      TL.showError(err);
    }
  });

  TL.on('units', () => { if (lastResult) showResult(lastResult); else thrust.setLabels({ yLabel: unit.label() }); });

  TL.liveJob('simulation').then((id) => { if (id) follow(id); });
})();
