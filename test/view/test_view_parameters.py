"""The live view serves the graph's parameters to Foxglove's Parameters panel (real graph, real
WebSocket client speaking the Foxglove protocol, real bag).

A client connected to ``launch --realtime --view`` asks for every parameter and finds the
controllers' live gains; it sets one (accepted: the view answers with the new value and the
bag's /parameter_events holds the change), a bad value and a read-only parameter (refused:
the value stays, and a status message carries the node's reason, the loader's line).
"""

from __future__ import annotations

import asyncio
import json
import socket
import time
from pathlib import Path

import pytest
import websockets
from support import LOGS, launch_graph, wait_started

from ddmr_formation_ros.bag.reader import parameter_changes

pytestmark = pytest.mark.slow

KP = "/robot1/ctc_controller_node.controller.realtime.kp"
MASS = "/robot2/plant_node.robot.body_mass"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _request(ws, op: dict, timeout: float = 20.0) -> tuple[dict, list[str]]:
    """Send ``op`` and read until its parameterValues answer; returns (answer, statuses)."""
    await ws.send(json.dumps(op))
    statuses = []
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        frame = await asyncio.wait_for(ws.recv(), left)
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "status":
                statuses.append(msg["message"])
            elif msg["op"] == "parameterValues" and msg.get("id") == op["id"]:
                return msg, statuses
    raise AssertionError(f"no answer to {op}")


def _values(answer: dict) -> dict:
    return {p["name"]: p.get("value") for p in answer["parameters"]}


async def _session(port: int) -> dict:
    deadline = time.monotonic() + 30
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}",
                                          subprotocols=["foxglove.sdk.v1"], max_size=None)
            break
        except OSError:
            assert time.monotonic() < deadline, "the view did not listen"
            await asyncio.sleep(0.2)
    async with ws:
        info = json.loads(await ws.recv())
        out = {"capabilities": info.get("capabilities", [])}
        everything, _ = await _request(ws, {"op": "getParameters", "parameterNames": [],
                                            "id": "all"})
        out["all"] = _values(everything)
        ok, out["ok_status"] = await _request(ws, {"op": "setParameters", "id": "ok",
                                                   "parameters": [{"name": KP, "value": 400.0}]})
        out["ok"] = _values(ok)
        bad, out["bad_status"] = await _request(ws, {"op": "setParameters", "id": "bad",
                                                     "parameters": [{"name": KP, "value": -5.0}]})
        out["bad"] = _values(bad)
        fixed, out["fixed_status"] = await _request(
            ws, {"op": "setParameters", "id": "fixed",
                 "parameters": [{"name": MASS, "value": 5.0}]})
        out["fixed"] = _values(fixed)
        out["changed_at"] = time.time()
    return out


def test_parameters_panel_gets_and_sets_through_the_nodes(tmp_path: Path) -> None:
    port = _free_port()
    bag = tmp_path / "run"
    with launch_graph(tmp_path, "circle", "--realtime", "--duration", "10",
                      "--view", str(port)) as (proc, _):
        wait_started(proc, bag / LOGS / "formation_planner_node.log")
        seen = asyncio.run(_session(port))
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    assert "parameters" in seen["capabilities"]
    # Every node's parameters, by full node name: the live gain, the plant's physics.
    assert seen["all"][KP] == 900.0 and seen["all"][MASS] > 0, sorted(seen["all"])[:5]
    assert any(n.startswith("/formation_planner_node.") for n in seen["all"])
    assert seen["ok"] == {KP: 400.0} and not seen["ok_status"]
    # Refused: the value stays, the node's reason reaches the client.
    assert seen["bad"] == {KP: 400.0}
    assert any(KP in s and "controller.realtime.kp" in s and "-5" in s
               for s in seen["bad_status"]), seen["bad_status"]
    assert seen["fixed"][MASS] == seen["all"][MASS]
    assert any("read-only" in s for s in seen["fixed_status"]), seen["fixed_status"]
    # The accepted change is in the bag, as one from ros2 param set would be.
    changes = parameter_changes(bag)
    assert [(c.node, c.name, c.value) for c in changes] == [
        ("/robot1/ctc_controller_node", "controller.realtime.kp", 400.0)]
    assert abs(changes[0].stamp * 1e-9 - seen["changed_at"]) < 5.0
