// Runs page: history of sweeps, speed tests and simulations; downloads; delete with confirmation.
'use strict';
(() => {
  const { $, api } = TL;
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

  /** File names of a run: `files` (names or {name}) or `downloads` ({name, url}). */
  function fileNames(meta) {
    const files = (meta && (meta.files || meta.downloads)) || [];
    return Array.isArray(files) ? files.map((f) => (typeof f === 'string' ? f : f && f.name)).filter(Boolean) : [];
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

  function render() {
    const body = $('runs-table').tBodies[0];
    body.replaceChildren();
    const filter = $('kind-filter').value;
    const shown = runs.filter((r) => !filter || r.kind === filter)
      .sort((a, b) => String(b.created).localeCompare(String(a.created)));
    if (shown.length === 0) {
      const td = body.insertRow().insertCell();
      td.colSpan = 6;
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
      td.colSpan = 6;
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
  $('kind-filter').addEventListener('change', render);
  $('reload').addEventListener('click', load);
  load();
})();
