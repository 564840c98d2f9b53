// thrustlab: code shared by every page (loaded first, in <head>).
// - collects uncaught script errors in window.__errors (the browser tests read it),
// - TL.api: same-origin JSON calls that turn the API's error body into a readable message,
// - the e-stop (button, Space, Esc), the rig status bar and the arm dialog,
// - the lease: while this page controls the rig it sends a heartbeat every 500 ms; a page
//   that stops (closed, frozen, or throttled below one request per 2 s) loses the rig and
//   the motor stops (a background tab's timers still fire about once a second: it keeps it),
// - one EventSource on /api/stream per page, fanned out to the page scripts (TL.on),
// - the thrust unit the user chose (TL.thrust; SI inside, converted only for display) and
//   the page settings the browser remembers (TL.remember, TL.memory).
'use strict';

window.__errors = [];
window.addEventListener('error', (e) => {
  window.__errors.push(String(e.message || e.type));
});
window.addEventListener('unhandledrejection', (e) => {
  const r = e.reason;
  window.__errors.push('unhandled rejection: ' + String((r && r.message) || r));
});

const TL = (() => {
  /**
   * An API call that failed. `message` is what the server said, in words (it names the
   * field and the unit); `detail` is the request and status, for the curious (the error
   * banner shows it on hover); `field` is the request field at fault, when there is one.
   */
  class ApiError extends Error {
    constructor(status, code, message, detail, field) {
      super(message);
      this.status = status;
      this.code = code;
      this.detail = detail || '';
      this.field = field || null;
    }
  }

  /** What an HTTP status means, for an answer that carries no message of its own. */
  function statusWords(status) {
    if (status === 401 || status === 403) return 'the server refused the request (reload the page to get a new session)';
    if (status === 404) return 'the server has no such thing';
    if (status === 413) return 'the request is too large';
    if (status >= 500) return 'the server failed while answering (see its log)';
    return 'the server refused the request';
  }

  async function api(method, path, body) {
    const opts = { method, headers: { Accept: 'application/json' }, credentials: 'same-origin' };
    if (body !== undefined) {
      opts.headers['Content-Type'] = 'application/json';
      opts.body = JSON.stringify(body);
    }
    const detail = (status, code) => `${method} ${path} → ${status}${code ? ` ${code}` : ''}`;
    let resp;
    try {
      resp = await fetch(path, opts);
    } catch (e) {
      throw new ApiError(0, 'network', `The server does not answer: is thrustlab still running? (${e.message})`, `${method} ${path}`);
    }
    const text = await resp.text();
    let data = null;
    if (text) {
      try {
        data = JSON.parse(text);
      } catch (_) {
        if (resp.ok) {
          throw new ApiError(resp.status, 'bad_json', 'The server sent an answer this page cannot read', detail(resp.status));
        }
      }
    }
    if (!resp.ok) {
      const err = data && data.error;
      const code = (err && err.code) || `http_${resp.status}`;
      const words = (err && err.message) || statusWords(resp.status);
      throw new ApiError(resp.status, code, words, detail(resp.status, code), err && err.field);
    }
    return data;
  }

  const $ = (id) => document.getElementById(id);

  function setText(id, text) {
    const el = typeof id === 'string' ? $(id) : id;
    if (el) el.textContent = text;
  }

  /** The page's input for an API field (`plan.count` → `#count`, `max_thrust_n` → `#limit-max_thrust_n`). */
  function fieldInput(field) {
    const last = field.split('.').pop().replace(/\[\d+\]$/, '');
    for (const id of [field, last, `limit-${field}`]) {
      const el = document.getElementById(id);
      if (el && /^(INPUT|SELECT|TEXTAREA)$/.test(el.tagName)) return el;
    }
    return null;
  }

  /**
   * An error in words: an API message that starts with the request field at fault
   * ("plan.count: …") names the page's field instead (its label, or nothing when the input
   * says `data-label=""` because the message names it), and that field is marked.
   */
  function errorWords(err) {
    const msg = (err && err.message) || String(err);
    const field = err && err.field;
    if (!field || !msg.startsWith(`${field}: `)) return msg;
    const el = fieldInput(field);
    if (!el) return msg;
    el.classList.add('field-error');
    el.addEventListener('input', () => el.classList.remove('field-error'), { once: true });
    const rest = msg.slice(field.length + 2);
    const label = el.closest('label');
    const name = el.dataset.label !== undefined ? el.dataset.label
      : label ? label.textContent.trim().split('\n')[0].trim() : el.getAttribute('aria-label') || '';
    return name ? `${name}: ${rest}` : rest;
  }

  /** Shows a dismissable error in the banner under the status bar (and in `where`, if given). */
  function showError(err, where) {
    const msg = errorWords(err);
    const banner = $('error-banner');
    if (banner) {
      banner.replaceChildren();
      const span = document.createElement('span');
      span.textContent = msg;
      if (err && err.detail) span.title = err.detail;
      const close = document.createElement('button');
      close.type = 'button';
      close.className = 'btn btn-small';
      close.textContent = 'dismiss';
      close.addEventListener('click', () => { banner.hidden = true; });
      banner.append(span, close);
      banner.hidden = false;
    }
    if (where) {
      const el = typeof where === 'string' ? $(where) : where;
      if (el) {
        el.textContent = msg;
        el.classList.add('error-text');
      }
    }
  }

  function clearError(where) {
    const banner = $('error-banner');
    if (banner) banner.hidden = true;
    const el = typeof where === 'string' ? $(where) : where;
    if (el) el.classList.remove('error-text');
  }

  /** Formats a number with `digits` decimals; '–' for null, undefined and non-finite values. */
  function fmt(x, digits = 2) {
    return typeof x === 'number' && Number.isFinite(x) ? x.toFixed(digits) : '–';
  }

  /** Formats with 4 significant digits, switching to exponent form for very small/large values. */
  function sig(x, n = 4) {
    if (typeof x !== 'number' || !Number.isFinite(x)) return '–';
    const a = Math.abs(x);
    if (a !== 0 && (a < 1e-3 || a >= 1e6)) return x.toExponential(n - 1);
    return Number(x.toPrecision(n)).toString();
  }

  /** How a run ended, in words (the runtime's outcome: `{status, why | message}`). */
  function outcomeText(o) {
    if (!o) return '';
    if (typeof o === 'string') return o;
    switch (o.status) {
      case 'completed': return 'completed';
      case 'running': return 'running';
      case 'cut_off': return `cut off: ${o.message || (o.cutoff && o.cutoff.reason) || ''}`;
      case 'cancelled': return `cancelled (${o.why || 'by the operator'})`;
      default: return `${o.status}${o.why ? `: ${o.why}` : ''}${o.message ? `: ${o.message}` : ''}`;
    }
  }

  /** Reads a number input; throws a message naming the field when it is empty or not a number. */
  function num(id) {
    const el = $(id);
    const v = el ? Number(el.value) : NaN;
    if (!el || el.value.trim() === '' || !Number.isFinite(v)) {
      const label = el && el.closest('label');
      const name = label ? label.textContent.trim().split('\n')[0] : id;
      throw new Error(`"${name}" must be a number`);
    }
    return v;
  }

  // --- thrust unit ----------------------------------------------------------------------
  // SI inside: thrust is N everywhere in the data; the unit the user chose (remembered by
  // the browser) applies only when a number is shown.
  const THRUST_UNITS = {
    N: { n: 1, digits: 2 },
    gf: { n: 9.80665e-3, digits: 0 },
    kgf: { n: 9.80665, digits: 3 },
    lbf: { n: 4.4482216152605, digits: 3 },
  };
  const UNIT_KEY = 'thrustlab.thrust_unit';

  function storageGet(key) {
    try {
      return localStorage.getItem(key);
    } catch (_) {
      return null;
    }
  }

  function storageSet(key, value) {
    try {
      localStorage.setItem(key, value);
    } catch (_) {
      // Private mode or a full store: the choice holds until the page closes.
    }
  }

  const thrust = {
    /** The chosen unit: N, gf, kgf or lbf. */
    unit() {
      const u = storageGet(UNIT_KEY);
      return THRUST_UNITS[u] ? u : 'N';
    },
    /** Chooses the unit, remembers it and tells the page (`TL.on('units', …)`). */
    set(u) {
      if (!THRUST_UNITS[u]) return;
      storageSet(UNIT_KEY, u);
      const sel = $('thrust-unit');
      if (sel) sel.value = u;
      emit('units', u);
    },
    /** Newtons in one `u` (default: the chosen unit). */
    newtons(u = thrust.unit()) {
      return (THRUST_UNITS[u] || THRUST_UNITS.N).n;
    },
    /** Newtons in the chosen unit (null stays null). */
    of(n) {
      return typeof n === 'number' ? n / THRUST_UNITS[thrust.unit()].n : n;
    },
    /** Newtons in the chosen unit, formatted. */
    fmt(n, extraDigits = 0) {
      return fmt(thrust.of(n), THRUST_UNITS[thrust.unit()].digits + extraDigits);
    },
    /** "thrust (kgf)"-style label. */
    label(what = 'thrust') {
      return `${what} (${thrust.unit()})`;
    },
  };

  // --- remembered settings ---------------------------------------------------------------
  /**
   * Remembers the fields of `root` (a form or any element) in the browser under `key`: each
   * input and select with an id, except those marked `data-remember="no"`, is restored now
   * (marked `data-restored="yes"`, and a `change` event sent so that the page follows) and
   * saved whenever it changes. Data stay on the server; only what the user typed is kept.
   */
  function remember(root, key) {
    const el = typeof root === 'string' ? $(root) : root;
    if (!el) return;
    const store = `thrustlab.settings.${key}`;
    const fields = () => [...el.querySelectorAll('input[id], select[id], textarea[id]')]
      .filter((f) => f.dataset.remember !== 'no' && f.type !== 'button' && f.type !== 'submit');
    let saved = {};
    try {
      saved = JSON.parse(storageGet(store) || '{}') || {};
    } catch (_) {
      saved = {};
    }
    for (const f of fields()) {
      if (!Object.prototype.hasOwnProperty.call(saved, f.id)) continue;
      const v = saved[f.id];
      if (f.type === 'checkbox') f.checked = !!v;
      else if (f.tagName === 'SELECT' && ![...f.options].some((o) => o.value === v)) continue;
      else f.value = v;
      f.dataset.restored = 'yes';
      f.dispatchEvent(new Event('change', { bubbles: true }));
    }
    const save = () => {
      const out = {};
      for (const f of fields()) out[f.id] = f.type === 'checkbox' ? f.checked : f.value;
      storageSet(store, JSON.stringify(out));
    };
    el.addEventListener('input', save);
    el.addEventListener('change', save);
  }

  /** A remembered choice that is not a form field (which tests are overlaid, say). */
  const memory = {
    get(key, fallback) {
      try {
        const v = JSON.parse(storageGet(`thrustlab.${key}`));
        return v === null ? fallback : v;
      } catch (_) {
        return fallback;
      }
    },
    set(key, value) {
      storageSet(`thrustlab.${key}`, JSON.stringify(value));
    },
  };

  // --- stream -------------------------------------------------------------------------
  const listeners = { telemetry: [], job: [], open: [], lost: [], units: [] };
  let source = null;

  function on(event, fn) {
    (listeners[event] = listeners[event] || []).push(fn);
  }

  function emit(event, data) {
    for (const fn of listeners[event] || []) {
      try {
        fn(data);
      } catch (e) {
        window.__errors.push(`${event} handler: ${e.message}`);
        console.error(e);
      }
    }
  }

  function connect() {
    if (!window.EventSource) return;
    source = new EventSource('/api/stream');
    source.addEventListener('open', () => emit('open'));
    source.addEventListener('error', () => emit('lost'));
    for (const kind of ['telemetry', 'job']) {
      source.addEventListener(kind, (e) => {
        let data;
        try {
          data = JSON.parse(e.data);
        } catch (_) {
          return;
        }
        emit(kind, data);
      });
    }
  }

  // --- rig status ----------------------------------------------------------------------
  let lastState = { armed: false, cutoff: null };

  /** The cut-off in words (the server says it with units and the limit). */
  function cutoffReason(cutoff) {
    if (!cutoff) return null;
    if (typeof cutoff === 'string') return cutoff;
    return cutoff.message || cutoff.reason || 'cut off';
  }

  function renderState(state) {
    lastState = { ...lastState, ...state };
    const el = $('rig-status');
    if (!el) return;
    const reason = cutoffReason(lastState.cutoff);
    el.classList.remove('state-unknown', 'state-armed', 'state-disarmed', 'state-cutoff');
    if (reason) {
      el.textContent = 'CUT OFF';
      el.classList.add('state-cutoff');
    } else if (lastState.armed) {
      el.textContent = 'armed';
      el.classList.add('state-armed');
    } else {
      el.textContent = 'disarmed';
      el.classList.add('state-disarmed');
    }
    const banner = $('cutoff-banner');
    if (banner) {
      banner.hidden = !reason;
      if (reason) banner.textContent = `CUT OFF: ${reason}. The motor is stopped. Fix the cause, then "Clear cut-off" and arm again.`;
    }
    const arm = $('arm');
    const disarm = $('disarm');
    const clear = $('clear');
    if (arm) arm.disabled = !!reason || !!lastState.armed;
    if (disarm) disarm.disabled = !lastState.armed;
    if (clear) clear.hidden = !reason;
  }

  /** Shows a rig state (`GET /api/rig`, or a command's answer). */
  function showRig(rig) {
    renderState({ armed: !!rig.armed, cutoff: rig.cutoff, youControl: !!rig.you_control });
    let note = '';
    if (rig.you_control) note = 'you control the rig';
    else if (rig.controlled_by_other) note = 'another session controls the rig (view only)';
    setText('control-note', note);
  }

  async function refreshRig() {
    try {
      const rig = await api('GET', '/api/rig');
      showRig(rig);
      return rig;
    } catch (e) {
      const el = $('rig-status');
      if (el) {
        el.textContent = 'rig unknown';
        el.className = 'state state-unknown';
      }
      setText('control-note', e.message);
      return null;
    }
  }

  async function estop() {
    try {
      await api('POST', '/api/rig/estop', {});
      renderState({ armed: false, cutoff: lastState.cutoff || 'emergency stop' });
      refreshRig();
    } catch (e) {
      showError(new Error(`EMERGENCY STOP FAILED: ${e.message}. Cut the power to the ESC.`));
    }
  }

  async function post(path, body = {}) {
    try {
      const r = await api('POST', path, body);
      clearError();
      await refreshRig();
      return r;
    } catch (e) {
      showError(e);
      return null;
    }
  }

  function isTyping(target) {
    if (!target || !target.tagName) return false;
    const tag = target.tagName.toLowerCase();
    if (tag === 'textarea' || tag === 'select' || target.isContentEditable) return true;
    if (tag === 'input') {
      const type = (target.type || '').toLowerCase();
      return !['checkbox', 'radio', 'button', 'submit', 'range'].includes(type);
    }
    return false;
  }

  function wire() {
    const stopBtn = $('estop');
    if (stopBtn) stopBtn.addEventListener('click', estop);
    // Esc always stops; Space stops unless the user is typing in a field. Space is swallowed
    // so that it does not also press a focused button (say, "Arm").
    document.addEventListener('keydown', (e) => {
      if (e.key === 'Escape') {
        estop();
      } else if ((e.key === ' ' || e.code === 'Space') && !isTyping(e.target)) {
        e.preventDefault();
        if (!e.repeat) estop();
      }
    }, true);
    document.addEventListener('keyup', (e) => {
      if ((e.key === ' ' || e.code === 'Space') && !isTyping(e.target)) e.preventDefault();
    }, true);

    const dialog = $('arm-dialog');
    const arm = $('arm');
    if (arm && dialog) {
      arm.addEventListener('click', () => {
        if (typeof dialog.showModal === 'function') dialog.showModal();
        else dialog.setAttribute('open', '');
      });
      $('arm-confirm').addEventListener('click', async () => {
        dialog.close ? dialog.close() : dialog.removeAttribute('open');
        await post('/api/rig/arm', { confirm: true });
      });
    }
    const disarm = $('disarm');
    if (disarm) disarm.addEventListener('click', () => post('/api/rig/disarm'));
    const clear = $('clear');
    if (clear) clear.addEventListener('click', () => post('/api/rig/clear'));

    let lastTelemetry = 0;
    let lastThrust = null;
    let streamed = { armed: null, cutoff: undefined };
    on('telemetry', (t) => {
      const now = performance.now();
      const cut = t.cutoff || null;
      // Each record carries a new object: compare what the cutoff says, not the object.
      const cutKey = cut ? JSON.stringify(cut) : null;
      if (t.armed !== streamed.armed || cutKey !== streamed.cutoff) {
        streamed = { armed: t.armed, cutoff: cutKey };
        // Keep the richer cutoff object (value, limit) from /api/rig when one is known.
        const cutoff = cut ? (lastState.cutoff || cut) : null;
        renderState({ armed: !!t.armed, cutoff });
        if (cut) refreshRig();
      }
      if (now - lastTelemetry > 100) {
        lastTelemetry = now;
        lastThrust = t.thrust_n;
        setText('status-thrust', thrust.fmt(t.thrust_n));
        setText('status-speed', fmt(t.speed_rpm, 0));
      }
    });
    const unitSel = $('thrust-unit');
    if (unitSel) {
      unitSel.value = thrust.unit();
      unitSel.addEventListener('change', () => thrust.set(unitSel.value));
    }
    const unitNames = () => {
      for (const e of document.querySelectorAll('.thrust-unit')) e.textContent = thrust.unit();
    };
    unitNames();
    on('units', () => {
      unitNames();
      setText('status-thrust', thrust.fmt(lastThrust));
    });
    on('lost', () => setText('control-note', 'live stream lost, reconnecting…'));
    on('open', () => refreshRig());

    renderState({});
    refreshRig();
    setInterval(refreshRig, 3000);
    // The lease: any request renews it; the heartbeat makes sure one goes out often enough.
    setInterval(async () => {
      if (!lastState.youControl) return;
      try {
        showRig(await api('POST', '/api/rig/heartbeat'));
      } catch (_) {
        // The status poll reports the problem.
      }
    }, 500);
    connect();
  }

  /**
   * Follows a job: polls `GET {path}/{id}` and listens to the stream's `job` events for its
   * progress. Calls onUpdate(job) on every change and resolves with the final job body.
   */
  function watchJob(path, id, onUpdate) {
    return new Promise((resolve, reject) => {
      let finished = false;
      let failures = 0;
      const terminal = (s) => s === 'done' || s === 'failed' || s === 'cancelled';
      on('job', (j) => {
        if (!finished && j.id === id && !terminal(j.status)) onUpdate(j);
      });
      const tick = async () => {
        if (finished) return;
        try {
          const job = await api('GET', `${path}/${encodeURIComponent(id)}`);
          failures = 0;
          onUpdate(job);
          if (terminal(job.status)) {
            finished = true;
            resolve(job);
            return;
          }
        } catch (e) {
          failures += 1;
          if (failures >= 5) {
            finished = true;
            reject(e);
            return;
          }
        }
        setTimeout(tick, 300);
      };
      tick();
    });
  }

  /** The id of a live (queued or running) job of `kind` on the server, or null. */
  async function liveJob(kind) {
    try {
      const jobs = (await api('GET', '/api/jobs')) || [];
      const j = jobs.find((x) => x.kind === kind && (x.status === 'queued' || x.status === 'running'));
      return j ? j.id : null;
    } catch (_) {
      return null;
    }
  }

  document.addEventListener('DOMContentLoaded', wire);

  return { api, ApiError, $, setText, showError, clearError, fmt, sig, num, outcomeText, on, refreshRig, watchJob, liveJob, estop,
    thrust, remember, memory };
})();
