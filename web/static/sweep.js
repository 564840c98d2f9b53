// Sweep page: plan editor (remembered by the browser), start/cancel, progress, live
// thrust-vs-duty plot, the steps with their power and efficiency, and thrust, power and
// efficiency against speed or command (performance.js, from the run's analysis).
'use strict';
(() => {
  const { $, api, num, fmt, thrust } = TL;
  const chart = new TLChart.Chart('sweep-chart', { title: 'Thrust against duty', xLabel: 'duty (%)',
    yLabel: thrust.label(), yZero: true, xRange: [0, 100], empty: 'start a sweep to see thrust against duty' });
  const plots = new TLPerf.Plots('sweep-performance', 'sweep-perf');
  let job = null;
  /** What the chart shows, SI: live samples [duty %, N] and the finished steps. */
  let live = [];
  let shown = null;

  function plan() {
    return {
      kind: $('kind').value,
      from: num('from'),
      to: num('to'),
      count: Math.round(num('count')),
      settle_s: num('settle_s'),
      measure_s: num('measure_s'),
    };
  }

  function summarize() {
    try {
      const p = plan();
      const duration = p.count * (p.settle_s + p.measure_s);
      const problems = [];
      if (p.from < 0 || p.to > 1) problems.push('duty must lie in 0…1');
      if (p.to < p.from) problems.push('"to" is below "from"');
      if (p.count < 1 || p.count > 200) problems.push('steps must be 1…200');
      $('plan-summary').textContent = problems.length
        ? problems.join('; ')
        : `${p.count} steps from ${fmt(p.from * 100, 0)} % to ${fmt(p.to * 100, 0)} % duty, about ${fmt(duration, 0)} s.`;
      $('plan-summary').classList.toggle('error-text', problems.length > 0);
    } catch (e) {
      $('plan-summary').textContent = e.message;
      $('plan-summary').classList.add('error-text');
    }
  }
  $('sweep-form').addEventListener('input', summarize);
  TL.remember('sweep-form', 'sweep');
  summarize();

  TL.on('telemetry', (t) => {
    if (job && typeof t.duty === 'number' && typeof t.thrust_n === 'number') {
      live.push([t.duty * 100, t.thrust_n]);
      chart.push('live', t.duty * 100, thrust.of(t.thrust_n));
    }
  });

  function showJob(j) {
    $('sweep-progress').value = typeof j.progress === 'number' ? j.progress : 0;
    $('sweep-status').textContent = `sweep ${j.id}: ${j.status}${typeof j.progress === 'number' ? ` (${fmt(j.progress * 100, 0)} %)` : ''}${j.message ? ' – ' + j.message : ''}`;
  }

  /** Draws the finished steps (SI) in the chosen thrust unit. */
  function drawSteps(steps) {
    const duty = steps.map((s) => s.duty * 100);
    chart.removeSeries('live');
    chart.setLabels({ yLabel: thrust.label() });
    chart.setBand('±1σ', duty, steps.map((s) => thrust.of(s.thrust_n - (s.thrust_std_n || 0))),
      steps.map((s) => thrust.of(s.thrust_n + (s.thrust_std_n || 0))), { color: '#0b63c5' });
    chart.addSeries('mean thrust', { kind: 'both', color: '#0b63c5' });
    chart.setData('mean thrust', duty, steps.map((s) => thrust.of(s.thrust_n)));
  }

  /** The step table and the performance plots: the run's analysis, else its steps alone. */
  async function showPerformance(result) {
    const steps = (result && result.steps) || [];
    let rows = TLPerf.fromSteps(steps);
    let a = null;
    TL.setText('steps-note', 'Reading the run files for power and efficiency…');
    if (result && result.run_id && steps.length) {
      const got = await TLPerf.analysis(result.run_id);
      a = got.a;
      if (a) rows = TLPerf.fromAnalysis(a, steps);
      TL.setText('steps-note', a
        ? 'Power and efficiency with RCbenchmark\'s meanings, from the sweep\'s run files (hover a header for its definition).'
        : `No power or efficiency: ${got.why}`);
    } else {
      TL.setText('steps-note', steps.length ? '' : 'The sweep recorded no step.');
    }
    shown = { steps, rows, a };
    TLPerf.fillTable($('sweep-results'), rows);
    plots.show(rows, a);
  }

  function showResult(result) {
    const steps = (result && result.steps) || [];
    drawSteps(steps);
    showPerformance(result);
    const link = $('sweep-run-link');
    link.replaceChildren();
    if (result && result.run_id) {
      const a = document.createElement('a');
      a.href = `/runs#run-${encodeURIComponent(result.run_id)}`;
      a.textContent = `run ${result.run_id}`;
      link.append(`Outcome: ${TL.outcomeText(result.outcome) || 'done'}. Saved as `, a, '.');
    }
  }

  TL.on('units', () => {
    chart.setLabels({ yLabel: thrust.label() });
    if (shown) {
      drawSteps(shown.steps);
      TLPerf.fillTable($('sweep-results'), shown.rows);
    } else if (chart.has('live')) {
      chart.setData('live', live.map((p) => p[0]), live.map((p) => thrust.of(p[1])));
    }
  });

  $('sweep-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    let body;
    try {
      body = { prop: $('prop').value, plan: plan(), unslewed: $('unslewed').checked };
    } catch (err) {
      TL.showError(err, 'sweep-status');
      return;
    }
    $('start-sweep').disabled = true;
    try {
      const started = await api('POST', '/api/sweeps', body);
      TL.clearError('sweep-status');
      await follow(started.id);
    } catch (err) {
      TL.showError(err, 'sweep-status');
      $('start-sweep').disabled = false;
    }
  });

  /** Follows sweep `id` to its end: progress, live samples, then the step table. */
  async function follow(id) {
    chart.clear();
    live = [];
    shown = null;
    chart.addSeries('live', { kind: 'points', color: '#9aa9b8', radius: 2, label: 'live samples' });
    $('sweep-results').tBodies[0].replaceChildren();
    $('sweep-run-link').replaceChildren();
    $('start-sweep').disabled = true;
    job = id;
    $('cancel-sweep').disabled = false;
    showJob({ id, status: 'queued', progress: 0 });
    try {
      const final = await TL.watchJob('/api/sweeps', id, showJob);
      showJob(final);
      if (final.result) showResult(final.result);
      if (final.status === 'failed') {
        TL.showError(new Error(`sweep failed: ${final.message || TL.outcomeText(final.result && final.result.outcome) || 'see the server log'}`), 'sweep-status');
      }
    } catch (err) {
      TL.showError(err, 'sweep-status');
    } finally {
      job = null;
      $('start-sweep').disabled = false;
      $('cancel-sweep').disabled = true;
    }
  }

  // A sweep started before a reload is still running on the server: follow it again.
  TL.liveJob('sweep').then((id) => { if (id) follow(id); });

  $('cancel-sweep').addEventListener('click', async () => {
    if (!job) return;
    try {
      await api('POST', `/api/sweeps/${encodeURIComponent(job)}/cancel`);
    } catch (err) {
      TL.showError(err, 'sweep-status');
    }
  });
})();

// Preselect the propeller the rig reports as mounted; on the virtual rig, say that choosing
// the other preset mounts it (with its motor) when the sweep starts.
TL.api('GET', '/api/rig').then((rig) => {
  const sel = document.getElementById('prop');
  if (!rig || typeof rig.prop !== 'string') return;
  if ([...sel.options].some((o) => o.value === rig.prop)) sel.value = rig.prop;
  const note = () => {
    const other = sel.value !== rig.prop;
    TL.setText('mount-note', !other ? `${rig.prop} is mounted`
      : rig.virtual ? `the virtual rig mounts the ${sel.value} (with its motor) when the sweep starts`
        : `the rig reports ${rig.prop} mounted: make sure the ${sel.value} is on the stand`);
  };
  sel.addEventListener('change', note);
  note();
}, () => {});
