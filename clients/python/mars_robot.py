"""A MARS robot client in the Python standard library alone.

A robot holds its own token (from `mars add-robot` or the robots page) and
talks to the robot API of `mars serve`:

    robot = MarsRobot("http://127.0.0.1:8080", token)
    robot.report_state("idle", battery_pct=87)      # at least every 30 s
    lease = robot.lease(wait_s=30)                  # None when nothing came
    if lease:
        try:
            robot.heartbeat(lease, feedback={"distance_remaining_m": 2.3})
            robot.ack(lease, "succeeded")
        except Cancelled:
            robot.confirm_cancel(lease)             # stop, then confirm
    robot.observe(jpeg, camera={"x_m": 1, "y_m": 0.3, "z_m": 1, "yaw_rad": 0,
                                "pitch_rad": 0.44},
                  robot={"x_m": 0.8, "y_m": 0.3, "yaw_rad": 0},
                  captured_ms=now_ms, depth=png16, depth_intrinsics=k)

Errors are exceptions: `Cancelled` (a caregiver cancelled the plan or an
emergency stop began: stop now), `Stopped` (under an emergency stop: hold
still), `MarsError` for the rest (its `status` is the HTTP status).
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request
import uuid
from typing import Any, Optional

__all__ = ["MarsRobot", "MarsError", "Cancelled", "Stopped"]

MODES = ("idle", "executing", "charging", "error", "manual", "offline")


class MarsError(Exception):
    """The server refused a request; `status` is the HTTP status (0: no answer)."""

    def __init__(self, status: int, message: str):
        super().__init__(f"{status}: {message}")
        self.status = status
        self.message = message


class Cancelled(MarsError):
    """The command was cancelled (by a caregiver or an emergency stop): stop doing it."""


class Stopped(MarsError):
    """The robot is under an emergency stop: hold still until a caregiver resumes it."""


class MarsRobot:
    """One robot's side of the MARS robot API (`/api/v1/robot`)."""

    def __init__(self, server: str, token: str, timeout_s: float = 45.0):
        self.base = server.rstrip("/") + "/api/v1/robot"
        self.token = token
        self.timeout_s = timeout_s

    def _post(self, path: str, body: Optional[dict] = None, timeout_s: Optional[float] = None,
              raw: Optional[tuple[str, bytes]] = None):
        data = None if body is None else json.dumps(body).encode()
        if raw is not None:
            data = raw[1]
        req = urllib.request.Request(self.base + path, data=data if data is not None else b"", method="POST")
        req.add_header("Authorization", f"Bearer {self.token}")
        if raw is not None:
            req.add_header("Content-Type", raw[0])
        elif data is not None:
            req.add_header("Content-Type", "application/json")
        try:
            with urllib.request.urlopen(req, timeout=timeout_s or self.timeout_s) as res:
                raw = res.read()
                return res.status, (json.loads(raw) if raw else None)
        except urllib.error.HTTPError as e:
            raw = e.read()
            try:
                message = json.loads(raw).get("error", raw.decode(errors="replace"))
            except (ValueError, AttributeError):
                message = raw.decode(errors="replace")
            if e.code == 423:
                raise Stopped(e.code, message) from None
            if e.code == 409 and "cancelled" in message:
                raise Cancelled(e.code, message) from None
            raise MarsError(e.code, message) from None
        except (urllib.error.URLError, OSError) as e:
            raise MarsError(0, f"no answer from {self.base}: {e}") from None

    def report_state(self, mode: str, battery_pct: Optional[int] = None) -> dict:
        """Reports what the robot is doing (one of `MODES`; `offline` signs off).
        The answer says within how many seconds to report again
        (`report_within_s`), and whether it is out of service or stopped."""
        if mode not in MODES:
            raise ValueError(f"mode {mode!r} is not one of {MODES}")
        body: dict[str, Any] = {"mode": mode}
        if battery_pct is not None:
            body["battery_pct"] = int(battery_pct)
        return self._post("/state", body)[1]

    def lease(self, wait_s: int = 0) -> Optional[dict]:
        """Waits up to `wait_s` (0-30) seconds for this robot's next command;
        the lease (`id`, `lease_token`, `command`, ...), or None. Raises
        `MarsError` 429 when polls with this token come faster than one every
        250 ms for longer than a second (several clients sharing it)."""
        status, body = self._post(f"/lease?wait_s={int(wait_s)}", None, timeout_s=wait_s + 15)
        return body if status == 200 else None

    def heartbeat(self, lease: dict, feedback: Optional[dict] = None) -> dict:
        """Extends the lease, with feedback shaped like Nav2's NavigateToPose
        feedback: `current_pose` {x_m, y_m, yaw_rad}, `distance_remaining_m`,
        `estimated_time_remaining_s`, `number_of_recoveries`. Raises
        `Cancelled` when the command was cancelled."""
        body: dict[str, Any] = {"lease_token": lease["lease_token"]}
        if feedback is not None:
            body["feedback"] = feedback
        return self._post(f"/commands/{lease['id']}/heartbeat", body)[1]

    def ack(self, lease: dict, outcome: str, reason: Optional[str] = None) -> dict:
        """Reports the outcome: `succeeded`, or `failed` with a reason (the
        robot gave up: the rest of the plan waits for the caregiver)."""
        body: dict[str, Any] = {"lease_token": lease["lease_token"], "outcome": outcome}
        if reason is not None:
            body["reason"] = reason
        return self._post(f"/commands/{lease['id']}/ack", body)[1]

    def confirm_cancel(self, lease: dict) -> dict:
        """Confirms the robot stopped a cancelled command (ROS 2's CANCELED)."""
        return self.ack(lease, "canceled")

    def observe(self, photo: bytes, camera: dict, robot: dict, captured_ms: int,
                depth: Optional[bytes] = None, depth_intrinsics: Optional[list] = None,
                depth_encoding: str = "mm", intrinsics: Optional[list] = None,
                room_id: Optional[int] = None, frame_id: str = "map",
                timeout_s: float = 120.0) -> dict:
        """Files what the camera sees: the photo's bytes (JPEG, PNG, WebP),
        `camera` {x_m, y_m, z_m, yaw_rad, pitch_rad (positive looks down)}
        and `robot` {x_m, y_m, yaw_rad} in the map `frame_id`, the capture
        time (ms since the epoch), optionally a 16-bit PNG depth image with
        its 3x3 matrix (row by row). It becomes an analysis whose draft plan
        waits for a caregiver; the answer has `analysis_id`, `plan_id`,
        `risks`, `high_risks` and `unresolved` (what MARS could not check: not safe). Raises `MarsError` 429 when filing faster
        than the server allows."""
        observation: dict[str, Any] = {"captured_ms": int(captured_ms), "frame_id": frame_id,
                                       "camera": camera, "robot": robot}
        if room_id is not None:
            observation["room_id"] = room_id
        if intrinsics is not None:
            observation["intrinsics"] = list(intrinsics)
        parts = [("observation", None, "application/json", json.dumps(observation).encode()),
                 ("photo", "photo", "application/octet-stream", photo)]
        if depth is not None:
            if depth_intrinsics is None:
                raise ValueError("a depth image needs its camera matrix (depth_intrinsics)")
            observation["depth"] = {"intrinsics": list(depth_intrinsics), "encoding": depth_encoding}
            parts[0] = ("observation", None, "application/json", json.dumps(observation).encode())
            parts.append(("depth", "depth.png", "image/png", depth))
        boundary = f"mars-{uuid.uuid4().hex}"
        body = bytearray()
        for name, filename, content_type, data in parts:
            file = f'; filename="{filename}"' if filename else ""
            body += (f"--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"{file}\r\n"
                     f"Content-Type: {content_type}\r\n\r\n").encode()
            body += data + b"\r\n"
        body += f"--{boundary}--\r\n".encode()
        return self._post("/observations", None, timeout_s=timeout_s,
                          raw=(f"multipart/form-data; boundary={boundary}", bytes(body)))[1]
