"""The dashboard's server side without a browser and without ROS: snapshot, requests, answers, HTTP."""

from __future__ import annotations

import json
import math
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from typing import Any

import pytest

pytest.importorskip("regen_suspension_msgs.msg")

from regen_suspension.nodes._cdr import CornerStateCodec
from regen_suspension.nodes._dashboard_server import WEB_DIR, DashboardServer, is_loopback
from regen_suspension.nodes._dashboard_state import (
    DashboardState,
    decode_clock,
    fault_names,
    parse_command,
    parse_damping_request,
)
from regen_suspension_msgs.msg import AxlePower, Fault, VehicleState

MODES = ("constant_ceq", "linear", "shunt", "skyhook", "groundhook", "open_circuit", "short_circuit")
CURRENT = {
    "damping.mode": "constant_ceq",
    "damping.ceq": 20.0,
    "damping.coefficient": 1500.0,
    "damping.shunt_resistance": 0.14,
    "damping.skyhook_gain": 2000.0,
    "damping.groundhook_gain": 2000.0,
}


def _corner_state(t: float, control_state: int = 2, **fields: float) -> bytes:
    codec = CornerStateCodec()
    values: list[Any] = []
    for name, (code, _size) in zip(codec.names, codec.kinds, strict=True):
        if code == "?":
            values.append(False)
        elif code in "QIB":
            values.append(int(fields.get(name, 0)))
        else:
            values.append(float(fields.get(name, 0.0)))
    sec, nsec = int(t), round((t - int(t)) * 1e9)
    return codec.encode(sec, nsec, "fl", 0, control_state, "constant_ceq", values)


def test_corner_state_becomes_readouts_in_display_units() -> None:
    st = DashboardState()
    omega = 2.0 * math.pi * 1000.0 / 60.0  # 1000 rpm
    st.on_corner_state(
        "fl", _corner_state(1.5, 2, pump_speed=omega, current_q_ref=3.5, power_dc=12.0, fault_flags=1 << 1)
    )
    snap = st.snapshot()
    fl = snap["corners"]["fl"]
    assert fl["status"] == "EXECUTING"
    assert fl["mode"] == "constant_ceq"
    assert fl["values"]["pump_speed_rpm"] == pytest.approx(1000.0)
    assert fl["values"]["iq_ref_A"] == 3.5 and fl["values"]["power_W"] == 12.0
    assert fl["faults"] == ["OVERTEMPERATURE"]
    assert snap["sim_time"] == pytest.approx(1.5)
    assert snap["corners"]["fr"]["status"] == "WAITING"
    json.dumps(snap, allow_nan=False)  # valid JSON: no NaN anywhere


def test_states_and_lost_corner_comes_back() -> None:
    st = DashboardState(lost_timeout=0.5)
    st.on_corner_state("rr", _corner_state(1.0, 1))
    assert st.snapshot()["corners"]["rr"]["status"] == "READY"
    st.on_corner_state("rr", _corner_state(1.1, 3))
    assert st.snapshot()["corners"]["rr"]["status"] == "FAULT"
    st.on_clock(2.0)  # sim time goes on, rr says nothing
    assert st.snapshot()["corners"]["rr"]["status"] == "LOST"
    st.on_corner_state("rr", _corner_state(2.01, 2))
    assert st.snapshot()["corners"]["rr"]["status"] == "EXECUTING"
    # leaving the graph shows LOST at once, rejoining is reported so its parameters are read again
    assert st.set_in_graph({"rr": True}) == []
    assert st.set_in_graph({"rr": False}) == []
    assert st.snapshot()["corners"]["rr"]["status"] == "LOST"
    assert st.snapshot()["corners"]["rr"]["lost_events"] == 1
    assert st.set_in_graph({"rr": True}) == ["rr"]


def test_axle_vehicle_battery_faults_and_nan() -> None:
    st = DashboardState()
    ap = AxlePower(power_sum=30.0, energy_sum=100.0, energy_damper_sum=400.0, eta_g=math.nan)
    st.on_axle_power("front", ap)
    vs = VehicleState(speed=50 / 3.6, distance=12.0, real_time_factor=1.0, step=10)
    vs.header.stamp.sec = 3
    st.on_vehicle_state(vs)

    class Batt:
        percentage, voltage, current, power_supply_status = 0.6, 48.5, 2.0, 1

    st.on_battery(Batt())
    f = Fault(code=Fault.OVERCURRENT, active=True, value=45.0, threshold=40.0, message="rr: overcurrent raised")
    f.corner.id = 3
    f.header.stamp.sec = 2
    st.on_fault(f)
    snap = st.snapshot()
    assert snap["axles"]["front"]["power_W"] == 30.0 and snap["axles"]["front"]["eta_g"] is None
    assert snap["vehicle"]["speed_kmh"] == pytest.approx(50.0)
    assert snap["battery"]["soc_pct"] == pytest.approx(60.0) and snap["battery"]["status"] == "charging"
    assert snap["faults"][-1]["corner"] == "RR" and snap["faults"][-1]["code"] == "OVERCURRENT"
    assert snap["sim_time"] == 3.0
    json.dumps(snap, allow_nan=False)
    assert fault_names(0b101) == ["OVERCURRENT", "DC_OVERVOLTAGE"]
    assert decode_clock(b"\x00\x01\x00\x00" + (7).to_bytes(4, "little") + (5 * 10**8).to_bytes(4, "little")) == 7.5


def test_strip_chart_keeps_the_last_window_and_restarts_on_a_jump_back() -> None:
    st = DashboardState(history_s=5.0)
    for k in range(100):
        st.on_clock(0.1 * k)
        st.sample()
    assert st.sample() is None  # sim time did not advance
    rows = st.history_message()["rows"]
    assert rows[-1][0] - rows[0][0] <= 5.0 and len(rows) == 51
    assert len(rows[0]) == len(DashboardState.columns())
    st.on_clock(0.5)  # a new run / a replay loop
    assert st.history_message()["rows"] == []


def test_damping_request_sends_only_changes_and_parses_numbers() -> None:
    ch = parse_damping_request(
        {
            "corner": "FL",
            "values": {"damping.mode": "constant_ceq", "damping.ceq": " 25 ", "damping.coefficient": "1500"},
        },
        CURRENT,
        MODES,
    )
    assert ch.corner == "fl" and ch.values == {"damping.ceq": 25.0} and not ch.errors
    ch = parse_damping_request({"corner": "fr", "values": {"damping.ceq": "abc", "damping.mode": "x"}}, CURRENT, MODES)
    assert ch.values == {}
    assert "not a number" in ch.errors["damping.ceq"] and "unknown law" in ch.errors["damping.mode"]
    # range checks are the corner's: -5 is sent, so that its reason is what the page shows
    assert parse_damping_request({"corner": "rl", "values": {"damping.ceq": "-5"}}, CURRENT, MODES).values == {
        "damping.ceq": -5.0
    }
    with pytest.raises(ValueError, match="unknown corner"):
        parse_damping_request({"corner": "xx", "values": {}}, CURRENT, MODES)
    with pytest.raises(ValueError, match="not a damping parameter"):
        parse_damping_request({"corner": "fl", "values": {"pace": "1"}}, CURRENT, MODES)
    assert parse_command({"corner": "RR", "command": "idle"}) == ("rr", 2)
    with pytest.raises(ValueError, match="unknown command"):
        parse_command({"corner": "rr", "command": "explode"})


def test_rejection_reason_goes_next_to_its_field_and_old_value_stays() -> None:
    st = DashboardState()
    st.on_parameters("fl", CURRENT)
    change = parse_damping_request({"corner": "fl", "values": {"damping.ceq": "-5"}}, CURRENT, MODES)
    reason = "Parameter damping.ceq out of range Min: 0.0, Max: 500.0, value: -5.0"
    out = st.param_result(change, False, reason)
    assert out["ok"] is False and reason in out["reasons"]["damping.ceq"]
    assert out["params"]["damping.ceq"] == 20.0
    assert reason in st.snapshot()["corners"]["fl"]["reasons"]["damping.ceq"]
    # an accepted value clears the reason and becomes the corner's value
    change = parse_damping_request({"corner": "fl", "values": {"damping.ceq": "30"}}, CURRENT, MODES)
    out = st.param_result(change, True, "")
    assert out["ok"] and out["params"]["damping.ceq"] == 30.0 and out["reasons"] == {}
    # a reason naming no field goes next to every field sent
    change = parse_damping_request(
        {"corner": "fl", "values": {"damping.mode": "shunt", "damping.shunt_resistance": "0.2"}},
        st.corners["fl"].params,
        MODES,
    )
    out = st.param_result(change, False, "damping: R_ext too small")
    assert set(out["reasons"]) == {"damping.mode", "damping.shunt_resistance"}
    cmd = st.command_result("rr", "idle", True, 1, "forced idle (b): EXECUTING -> READY")
    assert cmd == {
        "corner": "rr",
        "ok": True,
        "message": "idle: accepted: forced idle (b): EXECUTING -> READY",
        "state": "READY",
    }


# -- HTTP -----------------------------------------------------------------------------------
@pytest.fixture()
def server() -> Iterator[DashboardServer]:
    srv = DashboardServer("127.0.0.1", 0, lambda: [{"type": "history", "rows": []}, {"type": "snapshot", "n": 0}])
    srv.start()

    def ros_side() -> None:  # what the node's timer does: answer the queued requests
        while True:
            req = srv.requests.get()
            if req.kind == "stop":
                return
            req.finish({"ok": True, "echo": req.body, "kind": req.kind})

    t = threading.Thread(target=ros_side, daemon=True)
    t.start()
    try:
        yield srv
    finally:
        from regen_suspension.nodes._dashboard_server import Request

        srv.requests.put(Request("stop", {}))
        t.join(2)
        srv.close()


def _post(url: str, body: bytes, ctype: str = "application/json") -> tuple[int, dict[str, Any]]:
    req = urllib.request.Request(url, data=body, headers={"Content-Type": ctype}, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def test_http_page_assets_events_and_controls(server: DashboardServer) -> None:
    base = server.url
    assert server.port > 0 and base.startswith("http://127.0.0.1:")
    with urllib.request.urlopen(base, timeout=5) as r:
        page = r.read().decode()
    assert "road-test console" in page and "/static/uPlot.iife.min.js" in page
    for name in ("uPlot.iife.min.js", "uPlot.min.css", "uPlot.LICENSE.txt", "dashboard.js", "dashboard.css"):
        with urllib.request.urlopen(base + "static/" + name, timeout=5) as r:
            assert r.status == 200 and r.read()
    assert "MIT" in (WEB_DIR / "uPlot.LICENSE.txt").read_text()
    for bad in ("static/../dashboard.py", "static/%2e%2e/x", "nope"):
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(base + bad, timeout=5)
    # a late browser gets the history and the current snapshot at once, then the pushes
    with urllib.request.urlopen(base + "events", timeout=5) as ev:
        got = [ev.readline(), ev.readline(), ev.readline(), ev.readline()]
        assert json.loads(got[0][6:])["type"] == "history" and json.loads(got[2][6:])["n"] == 0
        server.publish({"type": "snapshot", "n": 1})
        deadline = time.monotonic() + 10.0
        line = ev.readline()
        while not line.startswith(b"data: ") and time.monotonic() < deadline:
            line = ev.readline()  # keep-alive comments every second
        assert line.startswith(b"data: "), "the pushed snapshot never arrived"
        assert json.loads(line[6:]) == {"type": "snapshot", "n": 1}
    status, body = _post(base + "api/param", json.dumps({"corner": "fl", "values": {"damping.ceq": "25"}}).encode())
    assert status == 200 and body["kind"] == "param" and body["echo"]["corner"] == "fl"
    status, body = _post(base + "api/command", b'{"corner": "rr", "command": "idle"}')
    assert status == 200 and body["kind"] == "command"
    # not JSON: refused (a page of another origin cannot post without a preflight)
    assert _post(base + "api/command", b"corner=rr", "application/x-www-form-urlencoded")[0] == 415
    assert _post(base + "api/command", b"[1, 2]")[0] == 400
    assert _post(base + "api/nothing", b"{}")[0] == 404


def test_no_answer_in_time_is_a_504() -> None:
    srv = DashboardServer("127.0.0.1", 0, lambda: [], timeout_s=0.2)
    srv.start()
    try:
        status, body = _post(srv.url + "api/command", b'{"corner": "rr", "command": "idle"}')
        assert status == 504 and "no answer" in body["message"]
    finally:
        srv.close()


def test_loopback_addresses() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4")
