"""Cost of the live view (`mcc-drake run --meshcat`) to a run: knee-contact on MuJoCo, PAIRS
back-to-back pairs in one interpreter, each pair one run without and one with the live view
(order alternating), DURATION s each, no recording, no plots; the ratio of the simulation
loop's wall times (summary wall_s), and the share of the loop's wall time spent drawing the
live view (summary live_view_s; robust to the machine's load, which the ratio is not). With
`--browser`, a headless Chromium (tests/test_browser_live.py) is connected to the live view
during the runs with it (its rendering then competes for the same cores, which is not the
run's own cost).

    PYTHONPATH=. python -m benchmarks.live_view_overhead [--browser]

Not part of `make bench` (a comparison, not a figure of the targets).
"""

from __future__ import annotations

import sys

import numpy as np

PAIRS = 3
DURATION = 4.0


def main() -> None:
    from pydrake.geometry import Meshcat

    from mcc_drake.run import run_scenario
    from mcc_drake.scenario import load_scenario

    scenario = load_scenario("knee-contact", [f"duration={DURATION}"])
    meshcat = Meshcat()
    browser = _open_browser(meshcat.web_url()) if "--browser" in sys.argv else None
    walls = {"off": [], "on": []}
    own = []  # the live view's own share of each run's loop wall time
    try:
        for i in range(2 * PAIRS):
            live = (i % 2 == 0) == (i // 2 % 2 == 0)
            result = run_scenario(scenario, None, record_html=False, plots=False,
                                  live_meshcat=meshcat if live else None)
            walls["on" if live else "off"].append(result.summary["wall_s"])
            if live:
                own.append(result.summary["live_view_s"] / result.summary["wall_s"])
            print(f"run {i}: live view {'on ' if live else 'off'} wall "
                  f"{result.summary['wall_s']:.2f} s"
                  + (f", drawing {result.summary['live_view_s']:.2f} s in "
                     f"{result.summary['live_view_frames']} frames" if live else ""), flush=True)
    finally:
        if browser is not None:
            browser.close()
    ratio = np.array(walls["on"]) / np.array(walls["off"])
    print(f"live view on / off wall time: median {np.median(ratio):.3f} "
          f"(pairs {', '.join(f'{r:.3f}' for r in ratio)})")
    print(f"time spent drawing / loop wall time: median {np.median(own):.3f} "
          f"(runs {', '.join(f'{r:.3f}' for r in own)})")


def _open_browser(url: str):
    import tempfile
    from pathlib import Path

    import tests.test_browser_recording as rec
    from tests.test_browser_live import LIVE_FLAGS

    rec.CHROMIUM_FLAGS = LIVE_FLAGS
    browser = rec.DevToolsPipe(Path(tempfile.mkdtemp(prefix="mcc_chromium_")))
    target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = browser.send("Target.attachToTarget", {"targetId": target, "flatten": True})
    browser.send("Page.navigate", {"url": url.replace("localhost", "127.0.0.1")},
                 session=session["sessionId"])
    return browser


if __name__ == "__main__":
    main()
