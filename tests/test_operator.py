"""The operator page's state and server, without a browser: what the state gives at a time t,
the token on every request, the WebSocket's state messages, and the buttons reaching
SUPERVISOR_COMMAND through Bus."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path
from typing import Any

import pytest
from ards import channels
from ards.lcm_bus import Bus
from ards.operator.state import Limits, OperatorState
from ards.workflow.config import WorkflowConfig
from fake_clock import FakeClock

pytest.importorskip("aiohttp", reason="aiohttp (the host extra) is not installed")

Workflow = channels.message_class("workflow_state_t")
Force = channels.message_class("force_sample_t")
Deflection = channels.message_class("deflection_t")
Completion = channels.message_class("completion_t")
Command = channels.message_class("supervisor_command_t")


def wf(phase: int, rnd: int = 0, results: tuple[int, ...] = (), msg: str = "") -> Any:
    m = Workflow()
    m.phase, m.cycle, m.average_completion, m.message = phase, 3, 0.5, msg
    m.palpation_round = rnd
    m.num_palpation_points = len(results)
    m.palpation_result = list(results)
    return m


def force(v: float) -> Any:
    m = Force()
    m.force_n = v
    return m


def feed(state: OperatorState) -> None:
    """40 s of force at 100 Hz, dD at 10 Hz (invalid every 10th), phases, completion."""
    for i in range(4000):
        state.on_event(channels.FORCE, force(i / 4000), 100.0 + i / 100)
    for i in range(400):
        d = Deflection()
        d.d_mean_mm, d.state = 0.01 * i, 2 if i % 10 == 0 else 0
        state.on_event(channels.DEFLECTION, d, 100.0 + i / 10)
    state.on_event(channels.WORKFLOW, wf(1), 100.0)
    state.on_event(channels.WORKFLOW, wf(2, msg="cycle 1"), 105.0)
    state.on_event(channels.WORKFLOW, wf(2, msg="cycle 2"), 110.0)  # same phase: no new segment
    state.on_event(channels.WORKFLOW, wf(3, 1, (1, 0, 0, 0)), 120.0)
    state.on_event(channels.WORKFLOW, wf(3, 1, (1, 2, 1, 1)), 125.0)
    state.on_event(channels.WORKFLOW, wf(4, 2, (0, 0, 0, 0)), 130.0)
    c = Completion()
    c.cycle, c.num_points, c.level, c.average = 2, 32, [i / 31 for i in range(32)], 0.5
    state.on_event(channels.COMPLETION, c, 111.0)


def make_state(window_s: float = 60.0) -> OperatorState:
    return OperatorState(Limits.from_config(WorkflowConfig()), window_s=window_s)


def test_snapshot_at_a_time_gives_what_was_known_then() -> None:
    s = make_state(window_s=10.0)
    feed(s)
    early = s.snapshot(107.0)
    assert early["workflow"]["phase"] == "DRILLING" and early["workflow"]["message"] == "cycle 1"
    assert [x["phase"] for x in early["timeline"]] == ["BASELINE", "DRILLING"]
    assert early["completion"] is None and early["palpation"] == []
    late = s.snapshot(131.0)
    assert [x["phase"] for x in late["timeline"]] == [
        "BASELINE", "DRILLING", "PALPATION", "REPEAT_DRILLING",
    ]  # fmt: skip
    assert late["timeline"][2]["t"] == pytest.approx(20.0)  # relative to the first event
    # round 1's last results, round 2 started with all pending
    assert late["palpation"] == [
        {"round": 1, "results": ["detachable", "non_detachable", "detachable", "detachable"]},
        {"round": 2, "results": ["pending"] * 4},
    ]
    assert len(late["completion"]["level"]) == 32


def test_traces_keep_the_window_and_mark_invalid_dd() -> None:
    s = make_state(window_s=10.0)
    feed(s)
    tr = s.traces(130.0)
    assert len(tr["force"]["t"]) == 1000  # 10 s at 100 Hz
    assert tr["force"]["t"][0] > 19.99 and tr["force"]["t"][-1] == pytest.approx(30.0)
    assert None in tr["dd"]["v"] and all(v is None or math.isfinite(v) for v in tr["dd"]["v"])
    since = s.traces(130.0, since=129.5)
    assert len(since["force"]["t"]) == 50


def test_health_rates_and_watchdogs() -> None:
    s = make_state()
    feed(s)
    h = {x["channel"]: x for x in s.health(139.99, None)["streams"]}
    assert h["FORCE"]["rate_hz"] == pytest.approx(100.0, abs=1.0)
    # the supervisor's own FORCE watchdog (2.5 periods at 128 Hz)
    assert h["FORCE"]["watchdog_s"] == pytest.approx(WorkflowConfig().safety.force_timeout_s)
    assert not h["FORCE"]["late"]
    later = {x["channel"]: x for x in s.health(141.0, None)["streams"]}
    assert later["FORCE"]["late"] and later["FORCE"]["rate_hz"] < 100
    # DEFLECTION's watchdog depends on the phase, as the supervisor's does
    from ards.workflow.machine import Phase

    assert s.watchdog_s(channels.DEFLECTION, Phase.PALPATION) == 0.5
    assert s.watchdog_s(channels.DEFLECTION, Phase.DRILLING) == 5.0
    assert s.watchdog_s(channels.DEFLECTION, Phase.IDLE) is None
    assert s.health(139.0, None)["sampler"] is None
    st = channels.message_class("sampler_status_t")()
    st.state, st.message, st.drops_total = 2, "recovered from a stall", 7
    s.on_event(channels.SAMPLER_STATUS, st, 139.5)
    h2 = s.health(139.9, None)
    assert h2["sampler"]["state"] == "degraded" and h2["sampler"]["drops_total"] == 7
    assert h2["vision"]["state"] == "non_detachable"  # the last dD of feed() was valid


async def _client_session(app: Any) -> Any:
    from aiohttp.test_utils import TestClient, TestServer

    client = TestClient(TestServer(app.make_app()))
    await client.start_server()
    return client


def test_token_is_needed_everywhere() -> None:
    from ards.operator.server import OperatorApp

    app = OperatorApp(make_state(), "sekrit", "live")

    async def go() -> None:
        client = await _client_session(app)
        try:
            for path in ("/", "/static/operator.js", "/frame", "/ws"):
                assert (await client.get(path)).status == 403
                assert (await client.get(path + "?token=wrong")).status == 403
            r = await client.get("/?token=sekrit")
            assert r.status == 200 and "uPlot.iife.min.js" in await r.text()
            # the cookie set by the page lets its static files and WebSocket in
            assert (await client.get("/static/vendor/uplot/uPlot.min.css")).status == 200
            ws = await client.ws_connect("/ws")
            assert (await asyncio.wait_for(ws.receive_json(), 60))["type"] == "hello"
            await ws.close()
        finally:
            await client.close()

    asyncio.run(go())


def test_websocket_state_and_commands_through_the_bus() -> None:
    from ards.operator.server import OperatorApp
    from ards.rig.supervisor_process import send_command

    bus = Bus("memq://")
    got: list[Any] = []
    bus.subscribe(channels.SUPERVISOR_COMMAND, got.append)
    codes = {"pause": Command.COMMAND_PAUSE, "stop": Command.COMMAND_STOP}
    state = make_state()
    feed(state)
    app = OperatorApp(
        state, "tok", "live",
        send_command=lambda name, note: send_command(bus, codes[name], note),
        clock=lambda: 131.0,
    )  # fmt: skip

    async def go() -> None:
        client = await _client_session(app)
        try:
            ws = await client.ws_connect("/ws?token=tok", headers={"Origin": "http://evil.example"})
        except Exception:
            ws = None
        assert ws is None  # another origin is refused
        try:
            ws = await client.ws_connect("/ws?token=tok")
            hello = await asyncio.wait_for(ws.receive_json(), 60)
            assert hello["limits"]["force_limit_n"] == 0.40
            first = await asyncio.wait_for(ws.receive_json(), 60)
            assert first["full"] and first["workflow"]["phase"] == "REPEAT_DRILLING"
            assert len(first["force"]["t"]) == 3101  # 100.00 .. 131.00 s: all within the minute
            await ws.send_json({"type": "command", "command": "pause"})
            ack = await next_of(ws, "ack")
            assert ack["ok"]
            await ws.send_json({"type": "command", "command": "stop"})
            assert not (await next_of(ws, "ack"))["ok"]  # stop needs the confirmation
            await ws.send_json({"type": "command", "command": "stop", "confirm": True})
            assert (await next_of(ws, "ack"))["ok"]
            await ws.send_json({"type": "command", "command": "self-destruct"})
            assert (await next_of(ws, "ack"))["error"] == "unknown command"
            pusher = asyncio.create_task(app.push_loop())  # what run_live runs
            try:
                await asyncio.sleep(0.6)
                session = next(iter(app.sessions))
                assert session.waiting  # no push before the page says it drew the last state
                await ws.send_json({"type": "ready"})
                push = await next_of(ws, "state")
            finally:
                pusher.cancel()
            assert not push["full"]  # pushes after the first carry only what is new
            await ws.close()
        finally:
            await client.close()

    asyncio.run(go())
    bus.drain()
    assert [m.command for m in got] == [Command.COMMAND_PAUSE, Command.COMMAND_STOP]
    assert all(m.arg == "operator page" for m in got)


async def next_of(ws: Any, kind: str) -> dict[str, Any]:
    """The next message of a kind, or a failure after 60 s (a bound on the whole wait: the
    server's heartbeat pings would restart a per-receive timeout for ever)."""

    async def wait() -> dict[str, Any]:
        while True:
            msg = json.loads((await ws.receive()).data)
            if msg["type"] == kind:
                return msg

    return await asyncio.wait_for(wait(), 60)


def test_view_mode_seeks_and_has_no_buttons(tmp_path: Path) -> None:
    import lcm
    from ards.operator.logview import load_state
    from ards.operator.server import OperatorApp

    log_path = tmp_path / "run.lcmlog"
    log = lcm.EventLog(str(log_path), "w", overwrite=True)
    for i in range(300):
        log.write_event(int(5e6 + i * 1e5), "FORCE_x", force(0.001 * i).encode())
    log.write_event(int(5e6), "WORKFLOW_x", wf(2).encode())
    log.write_event(int(20e6), "WORKFLOW_x", wf(8, msg="paused by the operator").encode())
    log.close()
    state, n = load_state(log_path, "_x", make_state().limits, progress=False)
    assert n == 302
    app = OperatorApp(state, "tok", "view")

    async def go() -> None:
        client = await _client_session(app)
        try:
            ws = await client.ws_connect("/ws?token=tok")
            hello = await asyncio.wait_for(ws.receive_json(), 60)
            assert hello["mode"] == "view" and hello["range"] == [0.0, pytest.approx(29.9)]
            end = await asyncio.wait_for(ws.receive_json(), 60)
            assert end["workflow"]["phase"] == "PAUSED"
            await ws.send_json({"type": "seek", "t": 10.0})
            at10 = await next_of(ws, "state")
            assert at10["workflow"]["phase"] == "DRILLING" and at10["full"]
            assert at10["force"]["t"][-1] == pytest.approx(10.0)
            await ws.send_json({"type": "command", "command": "pause"})
            assert not (await next_of(ws, "ack"))["ok"]
            await ws.close()
        finally:
            await client.close()

    asyncio.run(go())


def test_preview_file_versions(tmp_path: Path) -> None:
    import numpy as np
    from ards.operator.preview import PreviewFile, render_preview, write_jpeg

    img = np.full((100, 200, 3), 90, np.uint8)
    inner = np.zeros((60, 80), np.uint8)
    inner[20:40, 20:40] = 255
    out = render_preview(img, (10, 10, 80, 60), inner, None, (50, 40), 20, max_side=40)
    assert out.shape == (30, 40, 3)
    assert out[15, 15, 1] > out[15, 15, 0]  # the inner region tinted green
    pf = PreviewFile(tmp_path / "p.jpg")
    assert not pf.poll() and pf.version == 0
    write_jpeg(tmp_path / "p.jpg", out)
    assert pf.poll() and pf.version == 1 and pf.data[:2] == b"\xff\xd8"
    assert not pf.poll()
    write_jpeg(tmp_path / "p.jpg", out[:20])
    assert pf.poll() and pf.version == 2


def test_ards_up_starts_the_page_with_its_token_out_of_argv(tmp_path: Path) -> None:
    from ards.cli import build_parser
    from ards.cli.operator import TOKEN_ENV
    from ards.cli.up import rig_specs, sim_specs

    args = build_parser().parse_args(["up", "--sim", "--channel-suffix", "_x"])
    specs = {s.name: s for s in sim_specs(args, tmp_path, "_x", str(tmp_path / "rig.key"))}
    op = specs["operator"]
    token = op.env[TOKEN_ENV]
    assert len(token) >= 16 and not any(token in a for a in op.argv)
    assert op.argv[op.argv.index("--port") + 1] == "0"  # --sim: a free port, no collisions
    assert op.wait_for == [tmp_path / "operator.json"] and not op.critical
    assert "--preview" in specs["vision"].argv  # the vision process writes the stereo preview
    names = list(specs)
    assert names.index("operator") < names.index("world")  # up before anything moves
    off = build_parser().parse_args(["up", "--sim", "--no-operator"])
    assert "operator" not in {
        s.name for s in sim_specs(off, tmp_path, "", str(tmp_path / "rig.key"))
    }
    rig = tmp_path / "rig.toml"
    rig.write_text('[operator]\nbind = "0.0.0.0"\nport = 9000\n')
    args = build_parser().parse_args(["up", "--config", str(rig)])
    specs_rig, _, _, _ = rig_specs(str(rig), tmp_path, args)
    op = next(s for s in specs_rig if s.name == "operator")
    assert op.argv[op.argv.index("--bind") + 1] == "0.0.0.0"
    assert op.argv[op.argv.index("--port") + 1] == "9000"
    rig.write_text("[operator]\nport = 70000\n")
    from ards.config import ConfigError

    with pytest.raises(ConfigError, match=r"operator\.port"):
        rig_specs(str(rig), tmp_path, args)


def test_preview_detector_writes_now_and_then_and_passes_every_result(tmp_path: Path) -> None:
    import types

    import numpy as np
    from ards.operator.preview import PreviewDetector

    calls: list[bool] = []

    class FakeDetector:  # the DeflectionDetector surface the preview uses
        calib = types.SimpleNamespace(
            rectification=types.SimpleNamespace(rectify_left=lambda img: img)
        )
        path_centre_px, path_radius_px, has_baseline = (40.0, 30.0), 20.0, True

        def process(self, left: Any, right: Any, masks: bool = False) -> Any:
            calls.append(masks)
            inner = np.zeros((60, 80), np.uint8)
            inner[20:40, 30:50] = 255
            return types.SimpleNamespace(
                crop=(0, 0, 80, 60), inner_mask=inner if masks else None, outer_mask=None
            )

    now = FakeClock(0.0)
    pd = PreviewDetector(
        FakeDetector(), tmp_path / "p.jpg", now, every_s=0.5,
        history_dir=tmp_path / "hist", history_every_s=1.0,
    )  # fmt: skip
    img = np.full((60, 80, 3), 128, np.uint8)
    for i in range(20):  # 2 s at 10 frames per second
        now.t = i / 10
        pd.frame_seq = 100 + i
        assert pd.process(img, img).crop == (0, 0, 80, 60)
        pd.flush()
    assert calls.count(True) == 4 and len(calls) == 20  # at 0, 0.5, 1.0, 1.5 s
    assert pd.written == 4 and (tmp_path / "p.jpg").read_bytes()[:2] == b"\xff\xd8"
    assert sorted(p.name for p in (tmp_path / "hist").iterdir()) == [
        "preview_00000100.jpg", "preview_00000110.jpg",
    ]  # fmt: skip
