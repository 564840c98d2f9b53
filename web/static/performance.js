// thrustlab: a sweep's steps with their power and efficiency, as a table and as plots
// against speed or against command. Shared by the sweep page (the sweep just made) and the
// runs page (any stored sweep, re-plotted). The numbers are the server's: identify's
// analysis of the run files (GET /api/runs/{id}/analysis: RCbenchmark's meanings of power
// and efficiency, the fitted models); this file only converts units for display.
'use strict';

const TLPerf = (() => {
  const { fmt, thrust } = TL;
  const RPM_PER_RAD_S = 30 / Math.PI;
  const N_PER_GF = 9.80665e-3;
  const num = (v) => (typeof v === 'number' && Number.isFinite(v) ? v : null);

  /**
   * One row per step, SI: from identify's analysis (`performance[i]` is of `points[i]`),
   * with the thrust spread of the sweep's own `steps` where a step's command matches.
   */
  function fromAnalysis(a, steps) {
    const perf = (a && a.report && a.report.performance) || [];
    const points = (a && a.points) || [];
    return perf.map((p, i) => {
      const pt = points[i] || {};
      const e = p.efficiency || {};
      const match = (steps || []).find((s) => typeof p.command === 'number' && Math.abs(s.duty - p.command) < 1e-9);
      return {
        command: num(p.command),
        thrust_n: num(p.thrust_n),
        thrust_std_n: match ? num(match.thrust_std_n) : null,
        speed_rpm: num(p.speed_rad_s) === null ? null : p.speed_rad_s * RPM_PER_RAD_S,
        torque_nm: num(p.torque_nm),
        voltage_v: num(pt.battery_voltage_v),
        battery_current_a: num(pt.battery_current_a),
        motor_current_a: num(pt.motor_current_a),
        electrical_w: num(p.electrical_power_w),
        mechanical_w: num(p.mechanical_power_w),
        motor_eff: num(e.motor),
        overall_n_w: num(e.overall_n_per_w),
        propeller_n_w: num(e.propeller_n_per_w),
      };
    });
  }

  /** Rows from a sweep's stored steps alone (a run without run files): no power. */
  function fromSteps(steps) {
    return (steps || []).map((s) => ({
      command: num(s.duty),
      thrust_n: num(s.thrust_n),
      thrust_std_n: num(s.thrust_std_n),
      speed_rpm: num(s.speed_rpm),
      torque_nm: num(s.torque_nm),
      voltage_v: num(s.voltage_v),
      battery_current_a: null,
      // The sweep's `current_a` is the ESC's motor current (the battery's without an ESC link).
      motor_current_a: num(s.current_a),
      electrical_w: null,
      mechanical_w: null,
      motor_eff: null,
      overall_n_w: null,
      propeller_n_w: null,
    }));
  }

  /** The table's columns: header (with unit), what it means, and the cell. */
  function columns() {
    const u = thrust.unit();
    const pct = (x) => (x === null ? '–' : fmt(100 * x, 1));
    const perGf = (x) => (x === null ? '–' : fmt(x / N_PER_GF, 2));
    return [
      ['command (%)', 'duty (or normalised throttle) commanded', (r) => (r.command === null ? '–' : fmt(100 * r.command, 1))],
      [`thrust (${u})`, 'mean thrust of the step', (r) => thrust.fmt(r.thrust_n, 1)],
      [`thrust σ (${u})`, 'standard deviation of the thrust readings', (r) => thrust.fmt(r.thrust_std_n, 1)],
      ['speed (r/min)', 'mechanical speed', (r) => fmt(r.speed_rpm, 0)],
      ['torque (N·m)', 'reaction torque', (r) => fmt(r.torque_nm, 4)],
      ['battery voltage (V)', 'ESC input voltage', (r) => fmt(r.voltage_v, 2)],
      ['battery current (A)', 'ESC input current (RCbenchmark\'s "Current (A)")', (r) => fmt(r.battery_current_a, 2)],
      ['motor current (A)', 'the ESC\'s motor (phase-side) current', (r) => fmt(r.motor_current_a, 2)],
      ['electrical power (W)', 'battery voltage × battery current', (r) => fmt(r.electrical_w, 1)],
      ['mechanical power (W)', 'torque × speed (rad/s)', (r) => fmt(r.mechanical_w, 1)],
      ['motor efficiency (%)', 'mechanical / electrical power (motor and ESC)', (r) => pct(r.motor_eff)],
      ['overall efficiency (gf/W)', 'thrust / electrical power (RCbenchmark\'s "Overall Efficiency (gf/W)")', (r) => perGf(r.overall_n_w)],
      ['overall efficiency (N/W)', 'thrust / electrical power', (r) => fmt(r.overall_n_w, 4)],
      ['propeller efficiency (gf/W)', 'thrust / mechanical power', (r) => perGf(r.propeller_n_w)],
    ];
  }

  /** Fills `table` (a <table> with a <thead> and a <tbody>) with `rows`. */
  function fillTable(table, rows) {
    const cols = columns();
    const head = table.tHead || table.createTHead();
    head.replaceChildren();
    const hr = head.insertRow();
    for (const [h, why] of cols) {
      const th = document.createElement('th');
      th.textContent = h;
      th.title = why;
      hr.appendChild(th);
    }
    const body = table.tBodies[0] || table.createTBody();
    body.replaceChildren();
    for (const r of rows) {
      const tr = body.insertRow();
      for (const [, , cell] of cols) tr.insertCell().textContent = cell(r);
    }
  }

  /**
   * Four charts in `container` (thrust, power, efficiency, motor efficiency) against speed
   * or command (a choice the browser remembers); `prefix` names their ids.
   */
  class Plots {
    constructor(container, prefix) {
      this.box = typeof container === 'string' ? document.getElementById(container) : container;
      this.prefix = prefix;
      this.data = null;
      const bar = document.createElement('div');
      bar.className = 'toolbar';
      const label = document.createElement('label');
      label.textContent = 'plot against ';
      this.xSel = document.createElement('select');
      this.xSel.id = `${prefix}-x`;
      this.xSel.dataset.remember = 'no';
      for (const [v, t] of [['speed', 'speed (r/min)'], ['command', 'command (%)']]) {
        const o = document.createElement('option');
        o.value = v;
        o.textContent = t;
        this.xSel.appendChild(o);
      }
      this.xSel.value = TL.memory.get('perf_x', 'speed') === 'command' ? 'command' : 'speed';
      this.xSel.addEventListener('change', () => {
        TL.memory.set('perf_x', this.xSel.value);
        this.draw();
      });
      label.appendChild(this.xSel);
      bar.appendChild(label);
      const grid = document.createElement('div');
      grid.className = 'grid2';
      const svg = (name, aria) => {
        const s = document.createElementNS('http://www.w3.org/2000/svg', 'svg');
        s.id = `${prefix}-${name}`;
        s.setAttribute('class', 'chart');
        s.setAttribute('role', 'img');
        s.setAttribute('aria-label', aria);
        grid.appendChild(s);
        return s;
      };
      const small = { height: 260 };
      this.charts = {
        thrust: new TLChart.Chart(svg('thrust', 'thrust'), { ...small, title: 'Thrust', yZero: true, empty: 'no steps' }),
        power: new TLChart.Chart(svg('power', 'power'), { ...small, title: 'Power', yLabel: 'power (W)', yZero: true, empty: 'no power: the run has no voltage, current or torque' }),
        efficiency: new TLChart.Chart(svg('efficiency', 'efficiency'), { ...small, title: 'Efficiency: thrust per watt', yZero: true, empty: 'no efficiency: the run has no power' }),
        motor: new TLChart.Chart(svg('motor-efficiency', 'motor efficiency'), { ...small, title: 'Motor efficiency (motor and ESC)', yLabel: 'motor efficiency (%)', yZero: true, empty: 'no motor efficiency: the run has no torque or no power' }),
      };
      this.box.replaceChildren(bar, grid);
      TL.on('units', () => this.draw());
    }

    /** Shows `rows` (see fromAnalysis) with the models of analysis `a` (may be null). */
    show(rows, a) {
      this.data = { rows, a };
      this.draw();
    }

    draw() {
      if (!this.data) return;
      const { rows, a } = this.data;
      const bySpeed = this.xSel.value === 'speed';
      const x = (r) => (bySpeed ? r.speed_rpm : r.command === null ? null : 100 * r.command);
      const xLabel = bySpeed ? 'speed (r/min)' : 'command (%)';
      const xs = rows.map(x);
      const u = thrust.unit();
      const c = this.charts;
      for (const ch of Object.values(c)) ch.clear();

      c.thrust.setLabels({ xLabel, yLabel: `thrust (${u})`, title: bySpeed ? 'Thrust against speed' : 'Thrust against command' });
      if (bySpeed && a && (a.speed_model || []).length) {
        const m = a.speed_model;
        const sx = m.map((p) => p.speed_rad_s * RPM_PER_RAD_S);
        c.thrust.setBand('95 % band', sx, m.map((p) => thrust.of(p.lo_n)), m.map((p) => thrust.of(p.hi_n)), { color: '#0b63c5' });
        c.thrust.addSeries('model', { color: '#0b63c5', label: 'F = C_th n²' });
        c.thrust.setData('model', sx, m.map((p) => thrust.of(p.thrust_n)));
      } else if (!bySpeed && a && (a.command_model || []).length) {
        const m = a.command_model;
        c.thrust.addSeries('model', { color: '#0b63c5', label: 'throttle curve' });
        c.thrust.setData('model', m.map((p) => 100 * p.command), m.map((p) => thrust.of(p.thrust_n)));
      }
      c.thrust.addSeries('measured', { kind: 'points', color: '#d9480f' });
      c.thrust.setData('measured', xs, rows.map((r) => thrust.of(r.thrust_n)));

      c.power.setLabels({ xLabel });
      c.power.addSeries('electrical', { kind: 'both', color: '#c2255c', label: 'electrical (V × I, battery)' });
      c.power.setData('electrical', xs, rows.map((r) => r.electrical_w));
      c.power.addSeries('mechanical', { kind: 'both', color: '#2b8a3e', label: 'mechanical (Q × ω)' });
      c.power.setData('mechanical', xs, rows.map((r) => r.mechanical_w));

      c.efficiency.setLabels({ xLabel, yLabel: `efficiency (${u}/W)` });
      c.efficiency.addSeries('overall', { kind: 'both', color: '#7048e8', label: 'overall: thrust / electrical power' });
      c.efficiency.setData('overall', xs, rows.map((r) => thrust.of(r.overall_n_w)));
      c.efficiency.addSeries('propeller', { kind: 'both', color: '#e67700', label: 'propeller: thrust / mechanical power' });
      c.efficiency.setData('propeller', xs, rows.map((r) => thrust.of(r.propeller_n_w)));

      c.motor.setLabels({ xLabel });
      c.motor.addSeries('motor', { kind: 'both', color: '#2b8a3e' });
      c.motor.setData('motor', xs, rows.map((r) => (r.motor_eff === null ? null : 100 * r.motor_eff)));
    }
  }

  /** identify's analysis of stored sweep `id`, or null with the reason (no run files). */
  async function analysis(id) {
    try {
      return { a: await TL.api('GET', `/api/runs/${encodeURIComponent(id)}/analysis`), why: null };
    } catch (e) {
      return { a: null, why: e.message };
    }
  }

  return { fromAnalysis, fromSteps, fillTable, Plots, analysis };
})();
