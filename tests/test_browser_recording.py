"""Opens a Meshcat HTML recording in headless Chromium and checks that the scene draws.

Chromium is driven through the DevTools protocol over a pipe (--remote-debugging-pipe: JSON
messages separated by NUL bytes on file descriptors 3 and 4), so no websocket or browser
automation package is needed. The test collects console errors, uncaught exceptions, log
entries of level "error" and every network request that is not file:, data:, blob: or about:
(the recording must be self-contained), asks the page for the loaded animation, and takes a
screenshot whose pixel variance must show a drawn scene. Host resolution is disabled in the
browser, so a request to a CDN would also fail loudly.

Needs Debian's chromium at /usr/bin/chromium (`make chromium`); the test FAILS without it.
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import select
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from mcc_drake.analysis.recording import demo_recording

CHROMIUM = Path(os.environ.get("MCC_DRAKE_CHROMIUM", "/usr/bin/chromium"))
LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:", "chrome:", "devtools:")
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # software WebGL without a deprecation message
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--no-first-run",
    "--no-default-browser-check",
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--window-size=800,600",
    "--remote-debugging-pipe",
]


class DevToolsPipe:
    """Minimal Chrome DevTools protocol client over --remote-debugging-pipe."""

    def __init__(self, user_data_dir: Path) -> None:
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def remap_fds() -> None:  # the browser reads commands on fd 3, writes replies on fd 4
            # Copy above 10 first: a pipe end may already be fd 3 or 4 (and close-on-exec).
            r, w = (fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (to_browser_r, from_browser_w))
            os.dup2(r, 3)
            os.dup2(w, 4)

        self.process = subprocess.Popen(
            [str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={user_data_dir}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=remap_fds, close_fds=False,
        )  # fmt: skip
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict] = []

    def send(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = 60.0) -> dict:  # fmt: skip
        """Send a command and wait for its reply (events seen meanwhile go to self.events).
        timeout: a guard against a hung browser, not a speed bound (a Chromium starting on a
        machine at a load average of 5 once took over 20 s to answer)."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read(deadline)
            if reply is None:
                raise TimeoutError(f"no reply to {method} within {timeout} s")
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def pump(self, seconds: float) -> None:
        """Collect events for `seconds`."""
        deadline = time.monotonic() + seconds
        while (message := self._read(deadline)) is not None:
            self.events.append(message)

    def _read(self, deadline: float) -> dict | None:
        while b"\0" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            ready, _, _ = select.select([self._from_browser], [], [], remaining)
            if not ready:
                return None
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=5.0)
        except (OSError, RuntimeError, TimeoutError):
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self._to_browser)
        os.close(self._from_browser)


def open_in_chromium(html: Path, timeout_s: float = 20.0) -> dict:
    """Load `html` in headless Chromium; returns the screenshot (H, W, C) float array, the
    problems (console errors, exceptions, external requests) and the page's summary
    (_SUMMARY_JS; None if the page has no Meshcat viewer)."""
    with tempfile.TemporaryDirectory(prefix="mcc_chromium_") as profile:
        browser = DevToolsPipe(Path(profile))
        try:
            target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
            attach = {"targetId": target, "flatten": True}
            session = browser.send("Target.attachToTarget", attach)["sessionId"]
            for domain in ("Page", "Runtime", "Log", "Network"):
                browser.send(f"{domain}.enable", session=session)
            metrics = {"width": 800, "height": 600, "deviceScaleFactor": 1, "mobile": False}
            browser.send("Emulation.setDeviceMetricsOverride", metrics, session=session)
            browser.send("Page.navigate", {"url": html.resolve().as_uri()}, session=session)
            summary = _wait_for_scene(browser, session, timeout_s)
            shot = browser.send("Page.captureScreenshot", {"format": "png"}, session=session)
            browser.pump(0.2)
        finally:
            browser.close()
    import matplotlib.image

    image = matplotlib.image.imread(io.BytesIO(base64.b64decode(shot["data"])), format="png")
    return {"image": image, "problems": _problems(browser.events), "summary": summary}


def _evaluate(browser: DevToolsPipe, session: str, expression: str):
    params = {"expression": expression, "returnByValue": True}
    return browser.send("Runtime.evaluate", params, session=session)["result"].get("value")


def _wait_for_scene(browser: DevToolsPipe, session: str, timeout_s: float) -> dict | None:
    """Poll until the page's Meshcat viewer has loaded its animation (the last embedded
    command), let it draw, then return the page summary."""
    deadline = time.monotonic() + timeout_s
    ready = "typeof viewer !== 'undefined' && viewer.animator.duration > 0"
    while time.monotonic() < deadline and not _evaluate(browser, session, ready):
        browser.pump(0.25)
    browser.pump(1.0)
    has_viewer = _evaluate(browser, session, "typeof viewer !== 'undefined'")
    return _evaluate(browser, session, _SUMMARY_JS) if has_viewer else None


# Page-side summary: animation clips and duration, number of meshes in the scene, and the
# animated state (first left-knee cell colour, knee arrow visibility) at two seek times.
_SUMMARY_JS = """(() => {
  const a = viewer.animator;
  let meshes = 0;
  viewer.scene.traverse(o => { if (o.isMesh) meshes += 1; });
  const cell = viewer.scene_tree.find(["drake", "tactile", "left_knee", "c0", "<object>"]).object;
  const arrow = viewer.scene_tree.find(["drake", "forces", "left_knee"]).object;
  const at = t => {
    a.seek(t);
    return {color: cell.material.color.toArray(), arrow: arrow.visible};
  };
  const out = {clips: a.actions.length, duration: a.duration, meshes: meshes,
               t025: at(0.25), t075: at(0.75)};
  a.seek(a.duration);
  return out;
})()"""


def _problems(events: list[dict]) -> list[str]:
    problems = []
    for event in events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            text = " ".join(
                str(a.get("value", a.get("description", ""))) for a in params.get("args", [])
            )
            problems.append(f"console.{params['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            problems.append(
                f"exception: {details.get('exception', {}).get('description', details.get('text'))}"
            )
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            entry = params["entry"]
            problems.append(f"log error: {entry.get('text')} ({entry.get('url', '')})")
        elif method == "Network.requestWillBeSent":
            url = params.get("request", {}).get("url", "")
            if not url.startswith(LOCAL_SCHEMES):
                problems.append(f"network request to {url}")
    return problems


def require_chromium() -> None:
    if not (CHROMIUM.exists() and os.access(CHROMIUM, os.X_OK)):
        pytest.fail(
            f"{CHROMIUM} not found: the browser test needs Debian's chromium package. Install it "
            "with `make chromium` (apt-get install -y chromium) or set MCC_DRAKE_CHROMIUM.",
            pytrace=False,
        )


@pytest.fixture(scope="module")
def recording_html(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("browser") / "recording.html"
    demo_recording(duration=1.0).save_html(path)
    return path


def test_recording_draws_in_headless_chromium(recording_html):
    require_chromium()
    result = open_in_chromium(recording_html)
    assert result["problems"] == [], "browser reported:\n" + "\n".join(result["problems"])
    summary = result["summary"]
    assert summary["clips"] > 50, summary  # robot links + tactile sheets + cells + arrows
    assert summary["duration"] == pytest.approx(29 / 30, abs=0.05), summary
    assert summary["meshes"] > 200, summary  # robot meshes, scene boxes, cells, arrows
    # demo_recording presses cell 0 of each sheet fully at t = 0.25 s, not at all at 0.75 s, and
    # pushes the left knee only in the first half second.
    red, green = summary["t025"]["color"], summary["t075"]["color"]
    assert red[0] > 0.8 and red[1] < 0.2, summary
    assert green[1] > 0.6 and green[0] < 0.2, summary
    assert summary["t025"]["arrow"] and not summary["t075"]["arrow"], summary
    rgb = np.asarray(result["image"])[..., :3]
    assert rgb.shape[:2] == (600, 800)
    # A blank page (or a failed WebGL context) is uniform; a drawn scene is not.
    assert float(rgb.std()) > 0.05, f"screenshot looks blank (std {rgb.std():.4f})"
    assert len(np.unique((rgb * 15).round().reshape(-1, 3), axis=0)) > 30


def test_checker_catches_errors_and_network(tmp_path):
    require_chromium()
    page = tmp_path / "bad.html"
    page.write_text(
        '<html><body><script src="https://cdn.example.invalid/three.js"></script>'
        '<script>console.error("boom"); undefined_function();</script></body></html>'
    )
    problems = open_in_chromium(page, timeout_s=1.0)["problems"]
    assert any("network request to https://cdn.example.invalid" in p for p in problems), problems
    assert any("console.error: boom" in p for p in problems), problems
    assert any("undefined_function" in p for p in problems), problems


def test_missing_chromium_fails_clearly(monkeypatch):
    monkeypatch.setattr(f"{__name__}.CHROMIUM", Path("/nonexistent/chromium"))
    with pytest.raises(pytest.fail.Exception, match="make chromium"):
        require_chromium()
