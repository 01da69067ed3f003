"""The Python robot client against a real `mars serve` (a fresh SQLite
database, a caregiver who approves and cancels plans over the caregiver
API). Run by ./scripts/test.sh; MARS_BIN names the binary (default
target/release/mars)."""

import http.cookiejar
import json
import os
import re
import socket
import subprocess
import tempfile
import time
import unittest
import urllib.request
from pathlib import Path

from mars_robot import Cancelled, MarsError, MarsRobot

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("MARS_BIN", str(ROOT / "target/release/mars"))
PASSWORD = "correct horse battery"
DARKNET_DOG = "/usr/share/darknet/data/dog.jpg"
FIXTURE = ROOT / "tests/fixtures/doorway-blocked-by-chair.json"


def skip(reason: str) -> None:
    """Skips the running test, saying why; under CI (CI set) a skip is a
    failure, and the line is appended to MARS_SKIP_LOG when it names a file
    (./scripts/test.sh prints that file at the end)."""
    line = f"SKIPPED {reason}"
    if os.environ.get("CI", "").strip() not in ("", "0", "false"):
        raise AssertionError(f"{line}: under CI a skip is a failure")
    log = os.environ.get("MARS_SKIP_LOG")
    if log:
        with open(log, "a") as f:
            f.write(f"SKIPPED clients/python: {reason}\n")
    raise unittest.SkipTest(line)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Caregiver:
    """Signs in and calls the caregiver API with the session and CSRF token."""

    def __init__(self, url: str):
        self.url = url
        self.opener = urllib.request.build_opener(
            urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar()))
        me = self.call("POST", "/api/v1/auth/login", {"username": "carol", "password": PASSWORD})
        self.csrf = me["csrf_token"]

    def call(self, method: str, path: str, body=None):
        req = urllib.request.Request(self.url + path, method=method,
                                     data=None if body is None else json.dumps(body).encode())
        req.add_header("Content-Type", "application/json")
        if getattr(self, "csrf", None):
            req.add_header("X-CSRF-Token", self.csrf)
        with self.opener.open(req, timeout=30) as res:
            raw = res.read()
            return json.loads(raw) if raw else None

    def approved_plan(self, robot_id: int) -> str:
        scene = json.loads(FIXTURE.read_text())
        a = self.call("POST", "/api/v1/analyses", {"scene": scene})
        plan = f"plan-{a['id']}"
        self.call("POST", f"/api/v1/plans/{plan}/approve", {"robot_id": robot_id})
        return plan


class ClientAgainstMarsServe(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        if not Path(BIN).is_file():
            skip(f"no mars binary at {BIN} (cargo build --release)")
        cls.dir = tempfile.TemporaryDirectory()
        db = f"sqlite://{cls.dir.name}/mars.db"
        env = {**os.environ, "MARS_ADMIN_PASSWORD": PASSWORD, "RUST_LOG": "warn"}
        # The perception models, for observations: where the setup put them.
        env.setdefault("MARS_MODELS_DIR", str(ROOT / "models"))
        subprocess.run([BIN, "create-admin", "--database", db, "carol"], env=env, check=True,
                       capture_output=True)
        out = subprocess.run([BIN, "add-robot", "--database", db, "py-1"], env=env, check=True,
                             capture_output=True, text=True).stdout
        cls.token = re.search(r"token: (\S+)", out).group(1)
        port = free_port()
        cls.url = f"http://127.0.0.1:{port}"
        cls.server = subprocess.Popen(
            [BIN, "serve", "--database", db, "--listen", f"127.0.0.1:{port}", "--lease-s", "10",
             "--insecure-cookies"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(300):
            try:
                urllib.request.urlopen(cls.url + "/api/v1/status", timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        else:
            cls.server.kill()
            raise RuntimeError("mars serve did not start")
        cls.caregiver = Caregiver(cls.url)
        cls.robot_id = cls.caregiver.call("GET", "/api/v1/robots")[0]["id"]

    @classmethod
    def tearDownClass(cls):
        cls.server.terminate()
        cls.server.wait(timeout=10)
        cls.dir.cleanup()

    def robot_info(self):
        return next(r for r in self.caregiver.call("GET", "/api/v1/robots") if r["id"] == self.robot_id)

    def test_a_plan_runs_with_state_and_feedback_and_a_cancel_is_confirmed(self):
        robot = MarsRobot(self.url, self.token)
        answer = robot.report_state("idle", battery_pct=90)
        self.assertEqual(answer["report_within_s"], 30)
        self.assertEqual(self.robot_info()["connection"], "online")
        self.assertIsNone(robot.lease(wait_s=0), "nothing approved yet")

        plan = self.caregiver.approved_plan(self.robot_id)
        robot.report_state("executing", battery_pct=89)
        done = 0
        while (lease := robot.lease(wait_s=1)) is not None:
            self.assertEqual(lease["plan_id"], plan)
            robot.heartbeat(lease, feedback={"distance_remaining_m": 1.5,
                                             "estimated_time_remaining_s": 3.0,
                                             "number_of_recoveries": 0})
            view = self.caregiver.call("GET", f"/api/v1/plans/{plan}")
            running = [c for c in view["commands"] if c["status"] == "leased"]
            self.assertEqual(running[0]["feedback"]["distance_remaining_m"], 1.5)
            self.assertEqual(robot.ack(lease, "succeeded")["recorded"], "now")
            done += 1
        self.assertGreaterEqual(done, 2)
        self.assertEqual(self.caregiver.call("GET", f"/api/v1/plans/{plan}")["status"], "done")

        # Cancelled while it runs: the heartbeat says so, the robot confirms.
        plan = self.caregiver.approved_plan(self.robot_id)
        lease = robot.lease(wait_s=1)
        self.caregiver.call("POST", f"/api/v1/plans/{plan}/cancel", {})
        with self.assertRaises(Cancelled):
            robot.heartbeat(lease)
        self.assertEqual(robot.confirm_cancel(lease)["recorded"], "now")
        self.assertEqual(self.caregiver.call("GET", f"/api/v1/plans/{plan}")["status"], "cancelled")
        audit = self.caregiver.call("GET", "/api/v1/audit")
        rows = audit["entries"] if isinstance(audit, dict) else audit
        self.assertTrue(any(r["action"] == "cancel_confirmed" for r in rows))

        # A failure needs a reason; bad feedback and a wrong token are refused.
        plan = self.caregiver.approved_plan(self.robot_id)
        lease = robot.lease(wait_s=1)
        with self.assertRaises(MarsError) as e:
            robot.heartbeat(lease, feedback={"distance_remaining_m": -1})
        self.assertEqual(e.exception.status, 422)
        with self.assertRaises(MarsError) as e:
            robot.ack(lease, "failed")
        self.assertEqual(e.exception.status, 400)
        robot.ack(lease, "failed", reason="door locked")
        self.assertEqual(self.caregiver.call("GET", f"/api/v1/plans/{plan}")["status"], "failed")
        with self.assertRaises(MarsError) as e:
            MarsRobot(self.url, "mars_wrong").lease()
        self.assertEqual(e.exception.status, 401)
        robot.report_state("offline")
        self.assertEqual(self.robot_info()["connection"], "offline")

    def test_an_observation_becomes_an_analysis_with_the_robots_position(self):
        robot = MarsRobot(self.url, self.token)
        photo = Path(DARKNET_DOG).read_bytes() if Path(DARKNET_DOG).is_file() else None
        if photo is None:
            skip(f"no {DARKNET_DOG} (./scripts/test.sh installs darknet's photos)")
        now = int(time.time() * 1000)
        camera = {"x_m": 2.0, "y_m": 1.0, "z_m": 1.2, "yaw_rad": 1.5708, "pitch_rad": 0.3}
        answer = robot.observe(photo, camera=camera, robot={"x_m": 2.0, "y_m": 0.6, "yaw_rad": 1.5708},
                               captured_ms=now)
        # What MARS could not check is counted, never left out as if safe.
        self.assertGreater(answer["unresolved"], 0)
        a = self.caregiver.call("GET", f"/api/v1/analyses/{answer['analysis_id']}")
        self.assertEqual(a["created_by"], f"robot:{self.robot_id}")
        scene = a["report"]["scene"]
        self.assertEqual(scene["viewpoint"]["frame_id"], "map")
        # Facing the map's y from (2, 1): the robot 0.4 m behind the camera.
        x, y = scene["robot"]["position_m"]
        self.assertAlmostEqual(x, 0.0, places=4)
        self.assertAlmostEqual(y, -0.4, places=4)
        self.assertEqual(a["plan"]["status"], "draft", "the plan waits for a caregiver")
        # A depth image needs its camera; one from the future is refused.
        with self.assertRaises(ValueError):
            robot.observe(photo, camera=camera, robot={"x_m": 2.0, "y_m": 0.6, "yaw_rad": 0},
                          captured_ms=now, depth=b"x")
        with self.assertRaises(MarsError) as e:
            robot.observe(photo, camera=camera, robot={"x_m": 2.0, "y_m": 0.6, "yaw_rad": 0},
                          captured_ms=now + 3_600_000)
        self.assertEqual(e.exception.status, 422)
        self.assertIn("ahead of this server's clock", e.exception.message)


if __name__ == "__main__":
    unittest.main(verbosity=2)
