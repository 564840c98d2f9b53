// Identify page: choose sweep runs, fit (POST /api/identify), show measured thrust against the
// fitted model with its 95 % confidence band per propeller (the paper's Fig. 5), the parameter
// table and the diagnostics, the motor constants beside them (with the reasons for those the
// data could not give), and offer the parameter file for download.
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

  /** The report's propellers as [name, entry] pairs, whether it lists them or keys them by name. */
  function propellers(report) {
    const src = report.propellers || report.props || report.results || report;
    if (Array.isArray(src)) {
      return src.map((p, i) => [String(p.prop || p.propeller || p.name || `propeller ${i + 1}`), p]);
    }
    return Object.entries(src).filter(([, v]) => v && typeof v === 'object' && (v.c_th || v.points || v.fit));
  }

  /** Estimated parameters of one propeller: entries that look like {value, std_err, ci95}. */
  function parameters(entry) {
    return Object.entries(entry).filter(([, v]) => v && typeof v === 'object' && typeof v.value === 'number');
  }

  const UNITS = {
    c_th: 'N/(r/min)²',
    c_q: 'N·m/(r/min)²',
    k_t: 'N·s²/rad²',
    k_q: 'N·m·s²/rad²',
  };

  function interval(ci) {
    if (Array.isArray(ci) && ci.length === 2) return `[${sig(ci[0])}, ${sig(ci[1])}]`;
    if (ci && typeof ci === 'object') return `[${sig(ci.lo ?? ci.low ?? ci.lower)}, ${sig(ci.hi ?? ci.high ?? ci.upper)}]`;
    return '–';
  }

  /** Motor constants of the report, SI: key, symbol, unit. */
  const MOTOR = [
    ['k_t_nm_per_a', 'K_t', 'N·m/A'],
    ['k_e_v_s_per_rad', 'K_e', 'V·s/rad'],
    ['kv_rpm_per_v', 'Kv', 'r/min/V'],
    ['r_a_ohm', 'R_a', 'Ω'],
    ['i0_a', 'I₀', 'A'],
    ['j_kg_m2', 'J', 'kg·m²'],
    ['b_nm_s_per_rad', 'B', 'N·m·s/rad'],
    ['t_f_nm', 'T_f', 'N·m'],
    ['l_a_h', 'L_a', 'H'],
  ];

  /** The motor rows of propeller `name` into `body`, its refusals and remarks into `box`. */
  function showMotor(name, m, body, box) {
    if (!m || typeof m !== 'object') return;
    const rows = MOTOR.filter(([k]) => m[k] && typeof m[k].value === 'number');
    rows.forEach(([k, symbol, unit], i) => {
      const v = m[k];
      const tr = body.insertRow();
      if (i === 0) cell(tr, name, 'th').rowSpan = rows.length;
      const label = cell(tr, `${symbol} (${unit})`);
      if (k === 'k_t_nm_per_a' && m.k_t_source) label.title = `from the ${m.k_t_source}`;
      cell(tr, sig(v.value));
      cell(tr, v.std_err == null ? '–' : sig(v.std_err));
      cell(tr, interval(v.ci95));
    });
    const lines = [];
    if (m.error) lines.push(m.error);
    const refused = Array.isArray(m.not_identifiable) ? m.not_identifiable : [];
    // Parameters refused for the same reason share a line ("J, B, T_f refused: ...").
    const byReason = new Map();
    for (const n of refused) byReason.set(n.reason, [...(byReason.get(n.reason) || []), n.symbol || n.parameter]);
    for (const [reason, names] of byReason) lines.push(`${names.join(', ')} refused: ${reason}`);
    if (m.k_t_source && m.k_t_source.startsWith('K_e')) lines.push('K_t is taken equal to K_e (paper eq. 19)');
    if (lines.length === 0) return;
    const h = document.createElement('h3');
    h.textContent = `Motor, ${name}: ${m.status === 'identified' ? 'identified' : m.status === 'partial' ? 'partly identified' : 'not identified'}`;
    const ul = document.createElement('ul');
    for (const line of lines) {
      const li = document.createElement('li');
      li.textContent = line;
      ul.appendChild(li);
    }
    box.append(h, ul);
  }

  function diagnosticsText(d) {
    if (d == null) return [];
    if (typeof d === 'string') return [d];
    if (Array.isArray(d)) return d.map((x) => (typeof x === 'string' ? x : JSON.stringify(x)));
    return Object.entries(d).map(([k, v]) => {
      if (typeof v === 'number') return `${k}: ${sig(v)}`;
      if (typeof v === 'string') return `${k}: ${v}`;
      // A diagnosis object carries its plain-words summary in `verdict`.
      if (v && typeof v.verdict === 'string') {
        const flags = ['patterned', 'heteroscedastic'].filter((f) => v[f] === true);
        return `${k}: ${v.verdict}${flags.length ? ` [${flags.join(', ')}]` : ''}`;
      }
      return `${k}: ${JSON.stringify(v)}`;
    });
  }

  function showReport(report) {
    const charts = $('fit-charts');
    charts.replaceChildren();
    const body = $('param-table').tBodies[0];
    body.replaceChildren();
    const diag = $('diagnostics');
    diag.replaceChildren();
    const motorBody = $('motor-table').tBodies[0];
    motorBody.replaceChildren();
    const refusedBox = $('motor-refused');
    refusedBox.replaceChildren();
    const props = propellers(report);
    if (props.length === 0) {
      TL.showError(new Error('the identify report holds no propeller'), 'fit-status');
      return;
    }
    for (const [name, p] of props) {
      const fig = document.createElement('figure');
      fig.className = 'fit-figure';
      const svg = document.createElementNS('http://www.w3.org/2000/svg', 'svg');
      svg.id = `fit-chart-${name}`;
      svg.setAttribute('class', 'chart');
      svg.setAttribute('role', 'img');
      svg.setAttribute('aria-label', `thrust against speed, propeller ${name}`);
      fig.appendChild(svg);
      charts.appendChild(fig);
      const chart = new TLChart.Chart(svg, { title: `Propeller ${name}`, xLabel: 'speed (r/min)', yLabel: 'thrust (N)', yZero: true });
      const curve = p.curve || [];
      if (curve.length) {
        chart.setBand('95 % band', curve.map((c) => c.speed_rpm), curve.map((c) => c.lo), curve.map((c) => c.hi), { color: '#0b63c5' });
        chart.addSeries('model', { color: '#0b63c5' });
        chart.setData('model', curve.map((c) => c.speed_rpm), curve.map((c) => c.thrust_n));
      }
      const pts = p.points || [];
      chart.addSeries('measured', { kind: 'points', color: '#d9480f' });
      chart.setData('measured', pts.map((c) => c.speed_rpm), pts.map((c) => c.thrust_n));

      const params = parameters(p);
      // Plain numbers named with their unit (k_t_n_per_rad_s2, ...) are point estimates.
      for (const [k, v] of Object.entries(p)) if (typeof v === 'number' && !k.endsWith('_unit')) params.push([k, { value: v }]);
      if (p.fit && typeof p.fit === 'object') {
        for (const [k, v] of Object.entries(p.fit)) if (typeof v === 'number') params.push([`fit.${k}`, { value: v }]);
      }
      params.forEach(([key, v], i) => {
        const tr = body.insertRow();
        if (i === 0) {
          const th = cell(tr, name, 'th');
          th.rowSpan = params.length;
        }
        const unit = v.unit || p[`${key}_unit`] || UNITS[key];
        cell(tr, unit ? `${key} (${unit})` : key);
        cell(tr, sig(v.value));
        cell(tr, v.std_err == null ? '–' : sig(v.std_err));
        cell(tr, interval(v.ci95));
      });
      showMotor(name, p.motor, motorBody, refusedBox);
      const lines = diagnosticsText(p.diagnostics);
      if (lines.length) {
        const h = document.createElement('h3');
        h.textContent = `Diagnostics, ${name}`;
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
    if (report.params_url) {
      dl.href = report.params_url;
      dl.hidden = false;
    }
  }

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
})();
