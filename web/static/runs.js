// Runs page: history of sweeps, speed tests and simulations; downloads; a sweep's printable
// report; any run plotted again from what the server stored (a sweep's thrust, power and
// efficiency; a speed test's step response; a simulation's altitude); delete with
// confirmation.
'use strict';
(() => {
  const { $, api, fmt } = TL;
  let runs = [];
  let pending = null;

  const KIND = { sweep: 'sweep', speed_test: 'speed test', simulation: 'simulation' };

  function link(href, text, download) {
    const a = document.createElement('a');
    a.href = href;
    a.textContent = text;
    if (download) a.setAttribute('download', '');
    return a;
  }

  /** File names of a run (`RunMeta.files` of GET /api/runs). */
  function fileNames(meta) {
    return meta.files;
  }

  function fillFiles(run, td) {
    const base = `/api/runs/${encodeURIComponent(run.id)}`;
    td.replaceChildren(link(base, 'metadata (JSON)'));
    for (const n of fileNames(run)) {
      // A sweep's rig files are in a folder: `rig/raw.csv` keeps its `/` in the URL.
      const a = link(`${base}/files/${n.split('/').map(encodeURIComponent).join('/')}`, n, true);
      if (n.startsWith('rig/')) a.title = 'stand-driver run file, written as the sweep goes (thrustlab identify imports the three together)';
      td.append(' · ', a);
    }
  }

  /** The "plot" button of every run and the report link of a sweep with run files. */
  function fillView(run, td) {
    const plot = document.createElement('button');
    plot.type = 'button';
    plot.className = 'btn btn-small replot-run';
    plot.textContent = 'Plot';
    plot.title = 'plot this run again from what the server stored';
    plot.addEventListener('click', () => replot(run));
    td.appendChild(plot);
    if (run.kind === 'sweep' && fileNames(run).includes('rig/summary.csv')) {
      const a = link(`/api/runs/${encodeURIComponent(run.id)}/report`, 'Report');
      a.className = 'btn btn-small report-link';
      a.target = '_blank';
      a.rel = 'noopener';
      a.title = 'one printable HTML file: the plan, the steps, the curves with the fitted models, the constants and the exports';
      td.append(' ', a);
    }
  }

  // --- plotting a stored run -------------------------------------------------------------
  let perfPlots = null;
  const speedCharts = {};

  function section(which) {
    for (const k of ['sweep', 'speed', 'sim']) $(`replot-${k}`).hidden = k !== which;
    $('replot').hidden = false;
  }

  async function replot(run) {
    const title = `${KIND[run.kind] || run.kind} ${run.id}${run.label ? `: ${run.label}` : ''}`;
    TL.setText('replot-title', title);
    TL.setText('replot-note', 'Loading…');
    $('replot').hidden = false;
    try {
      if (run.kind === 'sweep') await replotSweep(run);
      else if (run.kind === 'speed_test') await replotSpeed(run);
      else if (run.kind === 'simulation') await replotSim(run);
      else TL.setText('replot-note', `A ${run.kind} has nothing to plot.`);
      $('replot').scrollIntoView({ block: 'start' });
    } catch (e) {
      TL.showError(e, 'replot-note');
    }
  }

  async function replotSweep(run) {
    section('sweep');
    if (!perfPlots) perfPlots = new TLPerf.Plots('replot-performance', 'replot-perf');
    const stored = await api('GET', `/api/runs/${encodeURIComponent(run.id)}`);
    const steps = (stored.result && stored.result.steps) || [];
    const { a, why } = await TLPerf.analysis(run.id);
    const rows = a ? TLPerf.fromAnalysis(a, steps) : TLPerf.fromSteps(steps);
    TL.setText('replot-note', a ? `${rows.length} steps, from the run files (power and efficiency with RCbenchmark's meanings).`
      : `${rows.length} steps from the stored result; no power or efficiency: ${why}`);
    perfPlots.show(rows, a);
    replotRows = rows;
    TLPerf.fillTable($('replot-steps'), rows);
  }
  let replotRows = null;
  TL.on('units', () => { if (replotRows) TLPerf.fillTable($('replot-steps'), replotRows); });

  function chart(id, opts) {
    if (!speedCharts[id]) speedCharts[id] = new TLChart.Chart(id, opts);
    return speedCharts[id].clear();
  }

  async function replotSpeed(run) {
    section('speed');
    const job = await api('GET', `/api/speed-tests/${encodeURIComponent(run.id)}`);
    const r = job.result || {};
    const sp = chart('replot-speed-chart', { title: 'Speed and reference', xLabel: 'time (s)', yLabel: 'speed (r/min)' });
    sp.addSeries('reference', { color: '#5c7080', dash: '7 5' });
    sp.setData('reference', r.t_s || [], r.ref_rpm || []);
    sp.addSeries('speed', { color: '#0b63c5', width: 2.5 });
    sp.setData('speed', r.t_s || [], r.speed_rpm || []);
    const du = chart('replot-duty-chart', { height: 220, title: 'Duty', xLabel: 'time (s)', yLabel: 'duty (%)', yZero: true });
    du.addSeries('duty', { color: '#2b8a3e' });
    du.setData('duty', r.t_s || [], (r.duty || []).map((d) => d * 100));
    const di = chart('replot-disturbance-chart', { height: 220, title: 'Disturbance estimate f̂', xLabel: 'time (s)',
      yLabel: `f̂ (${r.disturbance_unit || 'rad/s²'})` });
    di.addSeries('disturbance', { color: '#d9480f' });
    di.setData('disturbance', r.t_s || [], r.disturbance || []);
    const m = r.metrics || {};
    const body = $('replot-metrics').tBodies[0];
    body.replaceChildren();
    for (const [name, v] of [['rise time (s)', m.rise_time_s == null ? 'not reached' : fmt(m.rise_time_s, 3)],
      ['settling time (s)', m.settling_time_s == null ? 'not settled' : fmt(m.settling_time_s, 3)],
      ['overshoot (%)', fmt(m.overshoot_pct, 1)], ['IAE (r/min·s)', fmt(m.iae_rpm_s, 1)],
      ['achieved loop rate (Hz)', fmt(r.rate_hz, 1)]]) {
      const tr = body.insertRow();
      const th = document.createElement('th');
      th.textContent = name;
      tr.appendChild(th);
      tr.insertCell().textContent = v;
    }
    const g = r.gains || {};
    const gains = Object.entries(g).filter(([, v]) => typeof v === 'number').map(([k, v]) => `${k} = ${TL.sig(v, 3)}`).join(', ');
    TL.setText('replot-note', `${g.controller ? g.controller.toUpperCase() : 'controller'} ${gains}; ${TL.outcomeText(r.outcome) || job.status}.`);
  }

  async function replotSim(run) {
    section('sim');
    const job = await api('GET', `/api/simulations/${encodeURIComponent(run.id)}`);
    const r = job.result || {};
    const alt = chart('replot-altitude-chart', { title: `Altitude, ${r.scenario || 'scenario'}`, xLabel: 'time (s)', yLabel: 'altitude z (m)' });
    let ref = false;
    for (const [name, c] of Object.entries(r.controllers || {})) {
      const s = (c && c.series) || {};
      if (!ref && s.ref_m) {
        alt.addSeries('reference', { color: '#5c7080', dash: '7 5' });
        alt.setData('reference', s.t_s || [], s.ref_m);
        ref = true;
      }
      alt.addSeries(name, { label: name.toUpperCase(), width: 2.2 });
      alt.setData(name, s.t_s || [], s.z_m || []);
    }
    TL.setText('replot-note', `Scenario ${r.scenario || '–'}; the Altitude page shows the metrics of a new run.`);
  }

  function render() {
    const body = $('runs-table').tBodies[0];
    body.replaceChildren();
    const filter = $('kind-filter').value;
    const shown = runs.filter((r) => !filter || r.kind === filter)
      .sort((a, b) => String(b.created).localeCompare(String(a.created)));
    if (shown.length === 0) {
      const td = body.insertRow().insertCell();
      td.colSpan = 7;
      td.className = 'muted';
      td.textContent = runs.length ? 'No run of this kind.' : 'No runs yet: sweeps, speed tests and simulations are saved here.';
      return;
    }
    const highlight = decodeURIComponent(location.hash.replace(/^#run-/, ''));
    for (const r of shown) {
      const tr = body.insertRow();
      tr.id = `run-${r.id}`;
      if (r.id === highlight) tr.classList.add('highlight');
      tr.insertCell().textContent = r.created ? new Date(r.created).toLocaleString() : '–';
      const kind = KIND[r.kind] || r.kind;
      tr.insertCell().textContent = r.status && r.status !== 'done' ? `${kind} (${r.status})` : kind;
      tr.insertCell().textContent = r.label || '';
      tr.insertCell().textContent = typeof r.prop === 'string' ? r.prop : r.prop == null ? '–' : JSON.stringify(r.prop);
      const files = tr.insertCell();
      fillFiles(r, files);
      fillView(r, tr.insertCell());
      const del = document.createElement('button');
      del.type = 'button';
      del.className = 'btn btn-small btn-danger delete-run';
      del.textContent = 'Delete…';
      del.addEventListener('click', () => {
        pending = r.id;
        $('delete-id').textContent = r.id;
        $('delete-dialog').showModal();
      });
      tr.insertCell().appendChild(del);
    }
  }

  async function load() {
    try {
      runs = (await api('GET', '/api/runs')) || [];
      TL.clearError();
      render();
    } catch (e) {
      const body = $('runs-table').tBodies[0];
      body.replaceChildren();
      const td = body.insertRow().insertCell();
      td.colSpan = 7;
      TL.showError(e, td);
    }
  }

  $('delete-confirm').addEventListener('click', async () => {
    $('delete-dialog').close();
    if (!pending) return;
    const id = pending;
    pending = null;
    try {
      await api('DELETE', `/api/runs/${encodeURIComponent(id)}`);
      await load();
    } catch (e) {
      TL.showError(e);
    }
  });
  TL.remember('runs-toolbar', 'runs');
  $('kind-filter').addEventListener('change', render);
  $('reload').addEventListener('click', load);
  load();
})();
