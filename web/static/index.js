// Overview page: server health.
'use strict';
(async () => {
  try {
    const h = await TL.api('GET', '/api/health');
    TL.setText('health-status', h.status);
    TL.setText('health-version', h.version);
    TL.setText('health-rig', h.rig);
  } catch (e) {
    TL.showError(e, 'health-status');
  }
})();
