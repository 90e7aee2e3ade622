"""The operator page in a real browser: Debian's headless chromium, driven over the DevTools
protocol by Playwright, opens the page that `ards up --sim` serves, waits until the force trace
and the stereo image update, presses pause and sees PAUSED, resumes, then stops the trial
through the confirmation dialog. The recorded log must hold the page's commands.

Runs with ``ARDS_BROWSER=1`` (`make test-browser`, which installs chromium and playwright);
``ARDS_SCREENSHOT=PATH`` writes the screenshot taken while paused. Waits are generous and
nothing is timed: a loaded VM is slow, not wrong."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from ards import channels
from ards.auth import read_log
from test_rig_hil import RigRun, host_slack_s, wide_watchdogs  # noqa: F401 (fixtures)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.hil,
    pytest.mark.skipif(
        os.environ.get("ARDS_BROWSER") != "1",
        reason="a real chromium and minutes of a simulated rig: ARDS_BROWSER=1 (make test-browser)",
    ),
]
Command = channels.message_class("supervisor_command_t")
Workflow = channels.message_class("workflow_state_t")
WAIT_MS = 300_000  # per step; the VM is shared with other runs
ACTIVE = ["BASELINE", "DRILLING", "REPEAT_DRILLING", "PALPATION"]


def logged(log_path: Path, suffix: str) -> tuple[list[Any], list[int]]:
    """The run's commands and phases from its log (signed: auth.read_log unwraps them)."""
    commands, phases = [], []
    for _t, name, data in read_log(log_path, suffix):
        if name == channels.SUPERVISOR_COMMAND:
            commands.append(Command.decode(data))
        elif name == channels.WORKFLOW:
            phases.append(Workflow.decode(data).phase)
    return commands, phases


def test_the_page_shows_the_rig_and_its_buttons_drive_it(
    udpm_url: str,
    suffix: str,
    tmp_path: Path,
    wide_watchdogs: dict[str, Any],  # noqa: F811
) -> None:
    sync_api = pytest.importorskip("playwright.sync_api", reason="the browser extra: playwright")
    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("no chromium: ARDS_SETUP_EXTRAS=browser bash scripts/setup.sh")
    out = tmp_path / "run"
    # The rig must keep running while a slow, shared VM starts chromium: the widened watchdogs,
    # and time for the first DEFLECTION after the baseline (the detector can take seconds here).
    config = tmp_path / "workflow.toml"
    config.write_text(wide_watchdogs["config"].read_text() + "startup_timeout_s = 120.0\n")
    run = RigRun(
        udpm_url,
        suffix,
        out,
        config,
        "--scenario",
        "detachable",
        world_config=wide_watchdogs["world_config"],  # the arm's guard widened with them
    )
    try:
        url_file = out / "operator.json"
        run.wait("the operator page's URL", url_file.exists, 180)
        url = json.loads(url_file.read_text())["url"]
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=chromium, args=["--disable-gpu", "--disable-dev-shm-usage"]
            )
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.set_default_timeout(WAIT_MS)

            def wait(js: str) -> None:
                print(f"[browser] {time.strftime('%H:%M:%S')} waiting for {js}", flush=True)
                try:
                    page.wait_for_function(js, polling=500, timeout=WAIT_MS)
                except sync_api.TimeoutError:
                    state = page.evaluate("JSON.stringify(window.ards)")
                    raise AssertionError(f"the page never showed {js}: {state}") from None

            page.goto(url)
            wait("window.ards && window.ards.connected")
            n = page.evaluate("window.ards.forceUpdates")
            wait(f"window.ards.forceUpdates >= {n + 5} && window.ards.forcePoints > 100")
            wait("window.ards.frameLoads >= 2")  # the stereo image changed at least once
            wait(f"{json.dumps(ACTIVE)}.includes(window.ards.phase)")
            page.click("#btn-pause")
            wait("window.ards.phase === 'PAUSED'")
            assert page.inner_text("#phase") == "PAUSED"
            # the traces go on while paused: the page is live, not frozen
            n = page.evaluate("window.ards.forceUpdates")
            wait(f"window.ards.forceUpdates >= {n + 3}")
            shot = os.environ.get("ARDS_SCREENSHOT")
            print(f"[browser] {time.strftime('%H:%M:%S')} screenshot", flush=True)
            page.screenshot(path=shot or str(tmp_path / "operator_view.png"))
            page.click("#btn-resume")
            wait(f"{json.dumps(ACTIVE)}.includes(window.ards.phase)")
            page.click("#btn-stop")
            assert page.is_visible("#confirm-stop")  # stop asks first
            page.click("#confirm-yes")
            wait("window.ards.phase === 'ABORTED' || !window.ards.connected")
            browser.close()
        run.wait("the run to end", lambda: run.proc.poll() is not None, 300)
    finally:
        result = run.finish()
    commands, phases = logged(out / "trial.lcmlog", suffix)
    page_commands = [c.command for c in commands if c.arg == "operator page"]
    assert page_commands == [
        Command.COMMAND_PAUSE, Command.COMMAND_RESUME, Command.COMMAND_STOP,
    ], result  # fmt: skip
    assert Workflow.PHASE_PAUSED in phases
    paused_at = phases.index(Workflow.PHASE_PAUSED)
    assert any(p != Workflow.PHASE_PAUSED for p in phases[paused_at:]), "never resumed"
    assert phases[-1] == Workflow.PHASE_ABORTED
    check_view(sync_api, chromium, out / "trial.lcmlog")


def check_view(sync_api: Any, chromium: str, log_path: Path) -> None:
    """`ards view` of the same run: the slider takes the page back to before the pause."""
    view = subprocess.Popen(
        [sys.executable, "-m", "ards", "view", str(log_path), "--json"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        info = json.loads(view.stdout.readline())
        assert info["events"] > 1000 and info["frames"] >= 1
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=["--disable-gpu"])
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(info["url"])
            page.wait_for_function("window.ards.phase === 'ABORTED'", timeout=WAIT_MS)
            assert page.is_disabled("#btn-pause")  # a recorded run has no buttons
            # the slider to 1 s in (before the supervisor's first state), as a drag does
            page.eval_on_selector(
                "#slider", "s => { s.value = 1; s.dispatchEvent(new Event('input')); }"
            )
            page.wait_for_function(
                "window.ards.t < 2 && window.ards.phase !== 'ABORTED'", timeout=WAIT_MS
            )
            browser.close()
    finally:
        view.terminate()
        view.wait(timeout=30)
