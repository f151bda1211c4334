"""Render a page in headless Chromium over the DevTools protocol (``--remote-debugging-pipe``).

Standard library only: the protocol runs as NUL-terminated JSON over the child's fds 3
(commands in) and 4 (events and results out).
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ['chromium_path', 'render']

_IMAGES_JS = (
    'JSON.stringify([...document.images].map(i => [i.alt, i.complete, i.naturalWidth, i.naturalHeight]))'
)
# navigation start to the end of the load event, ms (the page's own render time, browser start excluded)
_LOAD_JS = "performance.getEntriesByType('navigation').map(e => e.loadEventEnd)[0] || -1"


def chromium_path() -> str | None:
    """The Chromium executable (Debian's ``chromium``), or None."""
    return shutil.which('chromium') or shutil.which('chromium-browser')


class _Cdp:
    def __init__(self, proc: subprocess.Popen[bytes], write_fd: int, read_fd: int) -> None:
        self.proc, self.wfd, self.rfd = proc, write_fd, read_fd
        self._buf = b''
        self._id = 0
        self.events: list[dict[str, Any]] = []

    def _read_one(self, deadline: float) -> dict[str, Any]:
        while b'\0' not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError('no answer from Chromium')
            ready, _, _ = select.select([self.rfd], [], [], left)
            if ready:
                chunk = os.read(self.rfd, 1 << 20)
                if not chunk:
                    raise ConnectionError('Chromium closed the DevTools pipe')
                self._buf += chunk
        raw, self._buf = self._buf.split(b'\0', 1)
        return json.loads(raw)

    def call(
        self,
        method: str,
        params: dict[str, Any] | None = None,
        *,
        session: str | None = None,
        timeout: float = 30.0,
    ) -> dict[str, Any]:
        self._id += 1
        msg: dict[str, Any] = {'id': self._id, 'method': method, 'params': params or {}}
        if session:
            msg['sessionId'] = session
        os.write(self.wfd, json.dumps(msg).encode() + b'\0')
        deadline = time.monotonic() + timeout
        while True:
            m = self._read_one(deadline)
            if m.get('id') == self._id:
                if 'error' in m:
                    raise RuntimeError(f'{method}: {m["error"]}')
                return m.get('result', {})
            self.events.append(m)

    def wait_event(self, method: str, timeout: float = 30.0) -> dict[str, Any]:
        for m in self.events:
            if m.get('method') == method:
                return m
        deadline = time.monotonic() + timeout
        while True:
            m = self._read_one(deadline)
            self.events.append(m)
            if m.get('method') == method:
                return m


def render(
    page: Path,
    *,
    screenshot: Path | None = None,
    width: int = 1200,
    height: int = 1600,
    timeout: float = 60.0,
) -> dict[str, Any]:
    """Load ``page``; returns ``{'images': [(alt, complete, naturalWidth, naturalHeight)], 'errors': [...]}``.

    ``load_ms`` in the result: navigation start to the end of the load event, ms (the
    page's own load and render, without the browser's start-up).

    ``errors`` collects console errors, uncaught exceptions and failed loads (log entries of
    level error). A screenshot of the viewport is written to ``screenshot`` if given.
    """
    exe = chromium_path()
    if exe is None:
        raise FileNotFoundError('chromium not installed')
    to_child_r, to_child_w = os.pipe()
    from_child_r, from_child_w = os.pipe()
    with tempfile.TemporaryDirectory(prefix='srm-chromium-') as profile:
        # The child gets our pipe ends as its fds 3 and 4, which --remote-debugging-pipe uses.
        # pass_fds keeps fd numbers 3 and 4 open after preexec_fn (close_fds runs after it).
        def child_fds() -> None:
            r, w = os.dup(to_child_r), os.dup(from_child_w)  # free 3 and 4 whatever the pipes got
            os.dup2(r, 3)
            os.dup2(w, 4)

        proc = subprocess.Popen(
            [
                exe,
                '--headless',
                '--no-sandbox',
                '--disable-gpu',
                '--disable-background-networking',
                '--disable-component-update',
                '--disable-sync',
                '--no-first-run',
                '--disable-extensions',
                '--disable-dev-shm-usage',
                f'--user-data-dir={profile}',
                '--remote-debugging-pipe',
                f'--window-size={width},{height}',
                'about:blank',
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=child_fds,  # noqa: PLW1509 (test helper, no threads running here)
            pass_fds=(3, 4),
        )
        os.close(to_child_r)
        os.close(from_child_w)
        cdp = _Cdp(proc, to_child_w, from_child_r)
        try:
            targets = cdp.call('Target.getTargets', timeout=timeout)['targetInfos']
            page_target = next(t for t in targets if t['type'] == 'page')
            session = cdp.call(
                'Target.attachToTarget', {'targetId': page_target['targetId'], 'flatten': True}
            )['sessionId']
            for domain in ('Page', 'Runtime', 'Log'):
                cdp.call(f'{domain}.enable', session=session)
            cdp.call(
                'Emulation.setDeviceMetricsOverride',
                {'width': width, 'height': height, 'deviceScaleFactor': 1, 'mobile': False},
                session=session,
            )
            cdp.call('Page.navigate', {'url': page.resolve().as_uri()}, session=session)
            cdp.wait_event('Page.loadEventFired', timeout)
            result = cdp.call(
                'Runtime.evaluate', {'expression': _IMAGES_JS, 'returnByValue': True}, session=session
            )
            images = json.loads(result['result']['value'])
            load = cdp.call(
                'Runtime.evaluate', {'expression': _LOAD_JS, 'returnByValue': True}, session=session
            )
            load_ms = float(load['result'].get('value', -1))
            if screenshot is not None:
                shot = cdp.call('Page.captureScreenshot', {'format': 'png'}, session=session, timeout=timeout)
                screenshot.write_bytes(base64.b64decode(shot['data']))
            time.sleep(0.2)  # let late console events arrive
            cdp.call('Runtime.evaluate', {'expression': '1'}, session=session)
            errors = []
            for m in cdp.events:
                method, params = m.get('method'), m.get('params', {})
                if method == 'Runtime.exceptionThrown':
                    errors.append(params['exceptionDetails'].get('text', 'exception'))
                elif method == 'Runtime.consoleAPICalled' and params.get('type') in ('error', 'assert'):
                    errors.append(
                        ' '.join(str(a.get('value', a.get('description', ''))) for a in params['args'])
                    )
                elif method == 'Log.entryAdded' and params['entry'].get('level') == 'error':
                    errors.append(params['entry'].get('text', ''))
            with contextlib.suppress(ConnectionError, TimeoutError, RuntimeError):
                cdp.call('Browser.close', timeout=5)
            return {'images': images, 'errors': errors, 'load_ms': load_ms}
        finally:
            os.close(to_child_w)
            os.close(from_child_r)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
