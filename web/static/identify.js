// Identify page: choose sweep runs, fit (POST /api/identify), show measured thrust against the
// fitted model with its 95 % confidence band per propeller (the paper's Fig. 5), the labelled
// parameter tables and the diagnostics, the motor constants beside them (with the reasons for
// those the data could not give), the parameter file for download, and the exports for
// flight stacks and simulators. The current parameters (kept across restarts) show at once.
'use strict';
(() => {
  const { $, api, sig } = TL;

  function cell(tr, text, tag = 'td') {
    const td = document.createElement(tag);
    td.textContent = text;
    tr.appendChild(td);
    return td;
  }

  async function loadRuns() {
    const list = $('run-list');
    try {
      const runs = (await api('GET', '/api/runs')) || [];
      const sweeps = runs.filter((r) => r.kind === 'sweep');
      list.replaceChildren();
      if (sweeps.length === 0) {
        const p = document.createElement('p');
        p.className = 'muted';
        p.append('No sweep runs yet: record one on the ');
        const a = document.createElement('a');
        a.href = '/sweep';
        a.textContent = 'Sweep page';
        p.append(a, '.');
        list.append(p);
        return;
      }
      const table = document.createElement('table');
      table.className = 'data';
      const head = table.createTHead().insertRow();
      for (const h of ['fit', 'propeller', 'label', 'created', 'id']) cell(head, h, 'th');
      const body = table.createTBody();
      for (const r of sweeps) {
        const tr = body.insertRow();
        const td = document.createElement('td');
        const box = document.createElement('input');
        box.type = 'checkbox';
        box.value = r.id;
        box.className = 'run-pick';
        box.setAttribute('aria-label', `fit run ${r.id}`);
        td.appendChild(box);
        tr.appendChild(td);
        cell(tr, r.prop || '–');
        cell(tr, r.label || '');
        cell(tr, r.created ? new Date(r.created).toLocaleString() : '–');
        cell(tr, r.id).className = 'mono';
      }
      list.append(table);
    } catch (e) {
      list.replaceChildren();
      TL.showError(e, list);
    }
  }

  /**
   * One propeller as the tables show it, from either the fit's report (POST /api/identify:
   * with the fit's quality, diagnostics, points and curve) or a stored parameter file
   * (GET /api/params/latest: the constants alone).
   */
  function fromReport(name, p) {
    return {
      name,
      c_th: p.c_th,
      c_q: p.c_q,
      k_t: p.k_t_n_per_rad_s2,
      k_q: p.k_q_nm_per_rad_s2,
      fit: p.fit || null,
      motor: p.motor || null,
      diagnostics: p.diagnostics || null,
      points: p.points || [],
      curve: p.curve || [],
      runs: p.runs || [],
    };
  }

  function fromParamFile(name, p) {
    const prop = p.propeller || {};
    return {
      name,
      c_th: p.c_th_n_per_rpm2,
      c_q: p.c_q_nm_per_rpm2,
      k_t: prop.k_t,
      k_q: prop.k_q,
      diameter_m: prop.diameter_m,
      pitch_m: prop.pitch_m,
      fit: null,
      motor: p.motor || null,
      diagnostics: null,
      points: [],
      curve: [],
      runs: p.sources || [],
    };
  }

  const finite = (x) => typeof x === 'number' && Number.isFinite(x);

  function interval(ci) {
    if (Array.isArray(ci) && ci.length === 2 && finite(ci[0]) && finite(ci[1])) return `[${sig(ci[0])}, ${sig(ci[1])}]`;
    return '–';
  }

  /** Adds the rows [quantity, symbol, estimate | number, unit, (format)] of propeller `name`. */
  function addRows(body, name, rows) {
    const shown = rows.filter(([, , v]) => v != null && (finite(v) || (typeof v === 'object' && finite(v.value))));
    shown.forEach(([quantity, symbol, v, unit, format], i) => {
      const tr = body.insertRow();
      if (i === 0) cell(tr, name, 'th').rowSpan = shown.length;
      cell(tr, quantity);
      cell(tr, symbol).className = 'mono';
      const e = typeof v === 'object' ? v : { value: v };
      const f = format || sig;
      cell(tr, f(e.value));
      cell(tr, finite(e.std_err) ? f(e.std_err) : '–');
      cell(tr, format ? '–' : interval(e.ci95));
      cell(tr, unit);
    });
  }

  function propellerRows(v) {
    const fit = v.fit || {};
    const t = TL.thrust;
    return [
      ['thrust coefficient', 'C_th', v.c_th, 'N/(r/min)²'],
      ['torque coefficient', 'C_q', v.c_q, 'N·m/(r/min)²'],
      ['thrust constant (SI)', 'k_T', v.k_t, 'N/(rad/s)²'],
      ['torque constant (SI)', 'k_Q', v.k_q, 'N·m/(rad/s)²'],
      ['diameter', 'D', v.diameter_m || null, 'm'],
      ['pitch', 'P', v.pitch_m || null, 'm'],
      ['thrust fit quality, through the origin (uncentred)', 'R²', fit.r2, '1', (x) => TL.fmt(x, 5)],
      ['thrust fit quality about the mean (centred)', 'R²_c', fit.r2_centred, '1', (x) => TL.fmt(x, 5)],
      ['thrust residual, root mean square', 'RMSE', finite(fit.rmse_n) ? t.of(fit.rmse_n) : null, t.unit(), (x) => sig(x)],
      ['steps fitted', 'n', fit.n, 'steps', (x) => String(x)],
      ['torque fit quality, through the origin', 'R²_Q', fit.torque_r2, '1', (x) => TL.fmt(x, 5)],
    ];
  }

  /** Motor constants of the report or the parameter file, SI: key, quantity, symbol, unit. */
  const MOTOR = [
    ['k_t_nm_per_a', 'torque constant', 'K_t', 'N·m/A'],
    ['k_e_v_s_per_rad', 'back-EMF constant', 'K_e', 'V·s/rad'],
    ['kv_rpm_per_v', 'speed constant', 'Kv', 'r/min/V'],
    ['r_a_ohm', 'armature resistance', 'R_a', 'Ω'],
    ['i0_a', 'no-load current', 'I₀', 'A'],
    ['j_kg_m2', 'rotor inertia (motor and propeller)', 'J', 'kg·m²'],
    ['b_nm_s_per_rad', 'viscous friction', 'B', 'N·m·s/rad'],
    ['t_f_nm', 'Coulomb friction', 'T_f', 'N·m'],
    ['l_a_h', 'armature inductance', 'L_a', 'H'],
  ];
  const SYMBOL = { k_t: 'K_t', k_e: 'K_e', r_a: 'R_a', i_0: 'I₀', j: 'J', b: 'B', t_f: 'T_f', l_a: 'L_a' };

  /** The motor rows of propeller `name` into `body`, its refusals and remarks into `box`. */
  function showMotor(name, m, body, box) {
    if (!m || typeof m !== 'object') return;
    const rows = MOTOR.map(([k, quantity, symbol, unit]) => [quantity, symbol, m[k], unit]);
    if (finite(m.pole_pairs)) rows.push(['magnet pole pairs', 'p', m.pole_pairs, 'pairs', (x) => String(x)]);
    addRows(body, name, rows);
    if (m.k_t_source && body.lastElementChild) {
      for (const tr of body.rows) if (tr.textContent.includes('K_t')) tr.title = `K_t from the ${m.k_t_source}`;
    }
    const lines = [];
    if (m.error) lines.push(m.error);
    const refused = Array.isArray(m.not_identifiable) ? m.not_identifiable : [];
    // Parameters refused for the same reason share a line ("J, B, T_f refused: ...").
    const byReason = new Map();
    for (const n of refused) byReason.set(n.reason, [...(byReason.get(n.reason) || []), n.symbol]);
    for (const [reason, names] of byReason) lines.push(`${names.join(', ')} not identified: ${reason}`);
    if (m.k_t_source && m.k_t_source.startsWith('K_e')) lines.push('K_t is taken equal to K_e (paper eq. 19)');
    if (lines.length === 0) return;
    const h = document.createElement('h3');
    const status = m.status === 'identified' ? 'identified' : m.status === 'partial' ? 'partly identified'
      : m.status ? 'not identified' : 'as stored';
    h.textContent = `Motor, ${name}: ${status}`;
    const ul = document.createElement('ul');
    for (const line of lines) {
      const li = document.createElement('li');
      li.textContent = line;
      ul.appendChild(li);
    }
    box.append(h, ul);
  }

  /** The residual diagnostics of the fits, in words (each carries its `verdict`). */
  function diagnosticsText(d) {
    if (!d || typeof d !== 'object') return [];
    const names = { thrust: 'thrust fit', torque: 'torque fit' };
    return Object.entries(d).filter(([, v]) => v && typeof v.verdict === 'string').map(([k, v]) => {
      const flags = [['patterned', 'residuals show a pattern'], ['heteroscedastic', 'spread grows with speed']]
        .filter(([f]) => v[f] === true).map(([, words]) => words);
      return `${names[k] || k}: ${v.verdict}${flags.length ? ` (${flags.join('; ')})` : ''}`;
    });
  }

  /** What the page shows: the propellers (view models) and their parameter file. */
  let state = { props: [], paramsId: null, fitted: false };

  function fitChart(v) {
    const fig = document.createElement('figure');
    fig.className = 'fit-figure';
    const svg = document.createElementNS('http://www.w3.org/2000/svg', 'svg');
    svg.id = `fit-chart-${v.name}`;
    svg.setAttribute('class', 'chart');
    svg.setAttribute('role', 'img');
    svg.setAttribute('aria-label', `thrust against speed, propeller ${v.name}`);
    fig.appendChild(svg);
    const t = TL.thrust;
    const chart = new TLChart.Chart(svg, { title: `Propeller ${v.name}`, xLabel: 'speed (r/min)', yLabel: t.label(), yZero: true });
    if (v.curve.length) {
      chart.setBand('95 % band', v.curve.map((c) => c.speed_rpm), v.curve.map((c) => t.of(c.lo)), v.curve.map((c) => t.of(c.hi)), { color: '#0b63c5' });
      chart.addSeries('model', { color: '#0b63c5', label: 'F = C_th n²' });
      chart.setData('model', v.curve.map((c) => c.speed_rpm), v.curve.map((c) => t.of(c.thrust_n)));
    }
    chart.addSeries('measured', { kind: 'points', color: '#d9480f' });
    chart.setData('measured', v.points.map((c) => c.speed_rpm), v.points.map((c) => t.of(c.thrust_n)));
    return fig;
  }

  function render() {
    const charts = $('fit-charts');
    const body = $('param-table').tBodies[0];
    const motorBody = $('motor-table').tBodies[0];
    const refusedBox = $('motor-refused');
    const diag = $('diagnostics');
    for (const e of [charts, body, motorBody, refusedBox, diag]) e.replaceChildren();
    if (!state.fitted) {
      const p = document.createElement('p');
      p.className = 'muted';
      p.textContent = state.props.length ? 'These parameters were loaded from the data folder: fit again to see the measured steps against the model.'
        : 'Fit to see the measured steps against the model.';
      charts.append(p);
    }
    for (const v of state.props) {
      if (state.fitted) charts.appendChild(fitChart(v));
      addRows(body, v.name, propellerRows(v));
      showMotor(v.name, v.motor, motorBody, refusedBox);
      const lines = diagnosticsText(v.diagnostics);
      if (lines.length) {
        const h = document.createElement('h3');
        h.textContent = `Diagnostics, ${v.name}`;
        const ul = document.createElement('ul');
        for (const line of lines) {
          const li = document.createElement('li');
          li.textContent = line;
          ul.appendChild(li);
        }
        diag.append(h, ul);
      }
    }
    const dl = $('download-params');
    if (state.paramsId) {
      dl.href = `/api/params/${encodeURIComponent(state.paramsId)}`;
      dl.hidden = false;
    }
  }
  TL.on('units', render);

  function showReport(report) {
    const props = Object.entries(report.propellers || {}).map(([name, p]) => fromReport(name, p));
    if (props.length === 0) {
      TL.showError(new Error('the identify report holds no propeller'), 'fit-status');
      return;
    }
    state = { props, paramsId: report.params_id || null, fitted: true };
    TL.setText('params-note', state.paramsId ? `Saved as parameter file ${state.paramsId}: it stays the current parameters after a restart.` : '');
    render();
    loadExports();
  }

  /** The newest parameters in the data folder (kept across restarts). */
  async function loadLatest() {
    let file;
    try {
      file = await api('GET', '/api/params/latest');
    } catch (e) {
      if (e.status !== 404) TL.showError(e, 'params-note');
      else TL.setText('params-note', 'No identified parameters yet.');
      return;
    }
    if (state.fitted || !file) return;
    state = {
      props: Object.entries(file.propellers || {}).map(([name, p]) => fromParamFile(name, p)),
      paramsId: file.id,
      fitted: false,
    };
    const when = file.created ? new Date(file.created).toLocaleString() : 'earlier';
    TL.setText('params-note', `Current parameters: ${file.id}, identified ${when} (${file.source || 'thrustlab'}) from ${state.props.map((v) => `${v.name}: ${v.runs.join(', ') || '–'}`).join('; ')}.`);
    render();
    loadExports();
  }

  // --- exports -----------------------------------------------------------------------------
  /** The vehicle query (`&mass_kg=…&rotors=…`), '' without one; throws on half a vehicle. */
  function vehicleQuery() {
    const m = $('mass_kg').value.trim();
    const r = $('rotors').value.trim();
    if (m === '' && r === '') return '';
    if (m === '' || r === '') throw new Error('give the take-off mass and the number of rotors together (or neither)');
    const mass = Number(m);
    const rotors = Number(r);
    if (!(mass > 0) || !Number.isFinite(mass)) throw new Error('the take-off mass must be a number above 0 kg');
    if (!Number.isInteger(rotors) || rotors < 1) throw new Error('the number of rotors must be a whole number, at least 1');
    return `&mass_kg=${encodeURIComponent(mass)}&rotors=${encodeURIComponent(rotors)}`;
  }

  let exportsTurn = 0;
  async function loadExports() {
    const box = $('exports');
    if (!state.paramsId || state.props.length === 0) return;
    let vq;
    try {
      vq = vehicleQuery();
      TL.setText('vehicle-note', vq ? 'the hover values are for this vehicle' : 'without a vehicle the hover values are left out (and said so in each file)');
      $('vehicle-note').classList.remove('error-text');
    } catch (e) {
      TL.setText('vehicle-note', e.message);
      $('vehicle-note').classList.add('error-text');
      return;
    }
    const turn = ++exportsTurn;
    const blocks = [];
    for (const v of state.props) {
      const block = document.createElement('div');
      block.className = 'export-block';
      const h = document.createElement('h3');
      h.textContent = `Propeller ${v.name}`;
      block.appendChild(h);
      try {
        const list = await api('GET', `/api/params/${encodeURIComponent(state.paramsId)}/exports?prop=${encodeURIComponent(v.name)}${vq}`);
        block.appendChild(exportButtons(v.name, list));
        block.appendChild(exportDetails(list));
      } catch (e) {
        const p = document.createElement('p');
        p.className = 'error-text';
        p.textContent = e.message;
        block.appendChild(p);
      }
      blocks.push(block);
    }
    if (turn === exportsTurn) box.replaceChildren(...blocks);
  }

  function exportButtons(prop, list) {
    const row = document.createElement('div');
    row.className = 'export-grid';
    for (const x of list.exports) {
      const a = document.createElement('a');
      a.className = 'btn export-link';
      a.dataset.format = x.format;
      a.dataset.prop = prop;
      a.textContent = `${x.title}${x.export ? ` (${x.export.file_name})` : ''}`;
      if (x.export) {
        a.href = x.url;
        a.setAttribute('download', x.export.file_name);
        a.title = `download the ${x.title} file`;
      } else {
        a.classList.add('disabled');
        a.setAttribute('aria-disabled', 'true');
        a.title = x.error || 'nothing to write';
      }
      row.appendChild(a);
    }
    const note = document.createElement('p');
    note.className = 'muted';
    note.textContent = list.run ? `Throttle curve and speed range from run ${list.run}.`
      : 'None of the runs these parameters came from has its run files any more: the throttle curve and speed range are left out.';
    const wrap = document.createElement('div');
    wrap.append(row, note);
    return wrap;
  }

  /** Every target's values with their origins, and what is missing and why. */
  function exportDetails(list) {
    const d = document.createElement('details');
    d.className = 'export-values';
    const sum = document.createElement('summary');
    sum.textContent = 'What each file holds, and where each number came from';
    d.appendChild(sum);
    const table = document.createElement('table');
    table.className = 'data';
    const head = table.createTHead().insertRow();
    for (const h of ['target', 'name', 'value', 'unit', 'from']) cell(head, h, 'th');
    const body = table.createTBody();
    for (const x of list.exports) {
      if (!x.export) {
        const tr = body.insertRow();
        cell(tr, x.title, 'th');
        const td = cell(tr, x.error || 'nothing to write');
        td.colSpan = 4;
        td.className = 'origin';
        continue;
      }
      const items = [...x.export.values.map((v) => [v.key, sig(v.value), v.unit, v.origin]),
        ...x.export.missing.map((m) => [m.key, 'not written', '', m.why]),
        ...x.export.warnings.map((w) => ['warning', '', '', w])];
      items.forEach(([k, v, u, o], i) => {
        const tr = body.insertRow();
        if (i === 0) cell(tr, x.title, 'th').rowSpan = items.length;
        cell(tr, k).className = 'mono';
        cell(tr, v);
        cell(tr, u);
        cell(tr, o).className = 'origin';
      });
    }
    d.appendChild(table);
    return d;
  }

  TL.remember('vehicle-form', 'identify');
  let vehicleTimer = 0;
  $('vehicle-form').addEventListener('input', () => {
    clearTimeout(vehicleTimer);
    vehicleTimer = setTimeout(loadExports, 400);
  });
  $('vehicle-form').addEventListener('submit', (e) => {
    e.preventDefault();
    loadExports();
  });

  $('fit').addEventListener('click', async () => {
    const picked = [...document.querySelectorAll('.run-pick:checked')].map((b) => b.value);
    $('fit').disabled = true;
    TL.setText('fit-status', 'fitting…');
    try {
      const report = await api('POST', '/api/identify', picked.length ? { runs: picked } : {});
      TL.clearError('fit-status');
      TL.setText('fit-status', picked.length ? `fitted ${picked.length} run(s)` : 'fitted the latest sweep of each propeller');
      showReport(report || {});
    } catch (e) {
      TL.showError(e, 'fit-status');
    } finally {
      $('fit').disabled = false;
    }
  });

  loadRuns();
  loadLatest();
})();
