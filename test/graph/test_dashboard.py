"""The road-test console in a real browser: ``up --dashboard --pace 1`` over real DDS, headless Chromium.

Brings the vehicle up with the dashboard, opens the page with Playwright for
Python driving Debian's ``chromium`` (``/usr/bin/chromium``, installed by
tools/setup.sh), finds every corner region and readout by its accessible name,
changes FL ``damping.ceq`` from the page and checks it with the corner's
parameter service, enters an invalid value and sees the node's reason with the
old value kept, presses RR OFF / ON and sees READY / EXECUTING, and saves a screenshot to
the test's tmp dir (and to docs/dashboard.png with ``REGEN_DASHBOARD_SCREENSHOT=docs``).
Both with the distributed graph and with ``--single-process``; the single process,
which has the capacity on two cores, must also hold real time with the browser
connected (the distributed graph's real-time factor is printed).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from test.conftest import REPO, Processes

pytestmark = [pytest.mark.graph, pytest.mark.slow]

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",  # sessions and CI run as root
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
CLI = [sys.executable, "-m", "regen_suspension.cli"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _state(port: int) -> dict[str, Any]:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=2) as r:
        data: dict[str, Any] = json.loads(r.read() or b"{}")
        return data


def _wait_all_executing(port: int, up: subprocess.Popen[str], timeout: float = 45.0) -> dict[str, Any]:
    end = time.monotonic() + timeout
    last: Any = None
    while time.monotonic() < end:
        if up.poll() is not None:
            raise AssertionError(f"up exited early: {up.stderr.read() if up.stderr else ''}")
        try:
            last = _state(port)
            corners = last.get("corners", {})
            if corners and all(c["status"] == "EXECUTING" and c["params"] for c in corners.values()):
                return last
        except OSError as exc:
            last = exc
        time.sleep(0.3)
    raise AssertionError(f"the dashboard never showed four executing corners: {last!r}")


def _rtf_samples(port: int, n: int, every_s: float = 0.3) -> list[float]:
    """Real-time factors of /vehicle/state as the dashboard shows them."""
    out = []
    for _ in range(n):
        v = _state(port)["vehicle"].get("real_time_factor")
        if v:  # 0 until the road vehicle has measured one
            out.append(float(v))
        time.sleep(every_s)
    return out or [0.0]


def _param_get(env: dict[str, str], corner: str, name: str) -> str:
    r = subprocess.run(
        [*CLI, "param", "get", corner, name], env=env, cwd=str(REPO), capture_output=True, text=True, timeout=30
    )
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium (tools/setup.sh installs it)")
@pytest.mark.parametrize("mode", ["distributed", "single_process"])
def test_dashboard_in_a_real_browser(procs: Processes, ros_env: dict[str, str], tmp_path: Path, mode: str) -> None:
    sync_api = pytest.importorskip("playwright.sync_api")
    port = _free_port()
    run_dir = tmp_path / "up"
    t_start = time.monotonic()
    up = procs.start(
        [
            *CLI,
            "up",
            *(["--single-process"] if mode == "single_process" else []),
            "--dashboard",
            str(port),
            "--pace",
            "1",
            "--duration",
            "120",
            "--quiet",
            "--log-dir",
            str(run_dir),
            "--domain-id",
            ros_env["ROS_DOMAIN_ID"],
        ],
        stdout=subprocess.DEVNULL,
    )
    _wait_all_executing(port, up)
    load_per_core = os.getloadavg()[0] / (os.cpu_count() or 1)
    before = _rtf_samples(port, 10)
    shot = tmp_path / "dashboard.png"
    rtf: list[float] = [0.0]
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1600, "height": 1000})
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(f"http://127.0.0.1:{port}/")
            expect = sync_api.expect
            expect(page.get_by_role("status", name="link")).to_have_text("live", timeout=10_000)

            # four regions laid out like the car, each with its readouts
            for c in ("FL", "FR", "RL", "RR"):
                region = page.get_by_role("region", name=c, exact=True)
                expect(region).to_be_visible()
                expect(region.get_by_label(f"{c} state", exact=True)).to_have_text("EXECUTING", timeout=10_000)
                for name in (f"{c} pump speed [rpm]", f"{c} iq ref [A]", f"{c} power [W]"):
                    text = region.get_by_label(name, exact=True).inner_text()
                    assert float(text) == float(text), f"{name}: {text!r}"
                for ctl in ("apply", "ON", "OFF", "Fault reset"):
                    expect(region.get_by_role("button", name=f"{c} {ctl}", exact=True)).to_be_enabled()
                expect(region.get_by_label(f"{c} damping mode", exact=True)).to_have_value("constant_ceq")
            for name in ("front power [W]", "rear power [W]", "battery SOC [%]"):
                expect(page.get_by_label(name, exact=True)).not_to_have_text("–", timeout=10_000)
            soc = float(page.get_by_label("battery SOC [%]", exact=True).inner_text())
            assert 0.0 < soc <= 100.0

            # a new c_eq from the page reaches the corner through its parameter service
            fl = page.get_by_role("region", name="FL", exact=True)
            ceq = fl.get_by_label("FL damping.ceq", exact=True)
            ceq.fill("31.5")
            fl.get_by_role("button", name="FL apply", exact=True).click()
            expect(fl.get_by_role("status").filter(has_text="applied")).to_have_text("applied ceq=31.5")
            assert _param_get(ros_env, "fl", "damping.ceq") == "damping.ceq: 31.5 (double)"

            # an invalid value: the corner's reason next to the field, the old value stays
            ceq.fill("-5")
            fl.get_by_role("button", name="FL apply", exact=True).click()
            # the reason is the field's accessible description (aria-describedby), shown beside it
            expect(ceq).to_have_accessible_description(re.compile(r"rejected: .*damping\.ceq"), timeout=10_000)
            reason = page.locator("#" + str(ceq.get_attribute("aria-describedby")))
            expect(reason).to_be_visible()
            print(f"FL damping.ceq -5: {reason.inner_text()}")
            expect(ceq).to_have_value("31.5")
            assert _param_get(ros_env, "fl", "damping.ceq") == "damping.ceq: 31.5 (double)"
            page.get_by_label("FL chart signal", exact=True).select_option("pump_speed_rpm")

            # RR OFF -> READY, RR ON -> EXECUTING through /rr/command
            rr = page.get_by_role("region", name="RR", exact=True)
            rr.get_by_role("button", name="RR OFF", exact=True).click()
            expect(rr.get_by_label("RR state", exact=True)).to_have_text("READY", timeout=10_000)
            assert float(rr.get_by_label("RR iq ref [A]", exact=True).inner_text()) == 0.0
            rr.get_by_role("button", name="RR ON", exact=True).click()
            expect(rr.get_by_label("RR state", exact=True)).to_have_text("EXECUTING", timeout=10_000)

            # real time held with the dashboard and this browser connected: RTF of /vehicle/state
            page.wait_for_timeout(3000)  # steady state: the page live, no CLI calls running
            rtf = _rtf_samples(port, 10)
            page.screenshot(path=str(shot), full_page=True)
            assert not errors, errors
        finally:
            browser.close()
    with_browser, without = statistics.median(rtf), statistics.median(before)
    print(f"real-time factor at pace 1: {without:.3f} before the browser, {with_browser:.3f} with it connected")
    if mode == "single_process":
        # real time held: the single process has ~3x capacity on 2 cores, enough for the browser too
        # (measured 0.998 before the browser, 1.000 with it; docs/dashboard.md)
        assert with_browser >= 0.95 and with_browser >= 0.95 * without, (rtf, before, load_per_core)
    # distributed: 7 node processes at pace 1 have ~1.1x capacity on these 2 cores and headless
    # Chromium takes its share (0.82-0.90 without, 0.67-0.71 with, docs/dashboard.md): reported above,
    # the controls are what this mode checks
    assert shot.stat().st_size > 20_000
    if os.environ.get("REGEN_DASHBOARD_SCREENSHOT") == "docs" and mode == "distributed":
        shutil.copyfile(shot, REPO / "docs" / "dashboard.png")
    assert up.poll() is None, "up ended before the test did"
    assert time.monotonic() - t_start < 60.0, "the browser test should stay under a minute"
