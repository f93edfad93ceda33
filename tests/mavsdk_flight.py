"""Drive the real autopilot with the real MAVSDK 4.1.0 (``mavsdk.asyncio``, the ctypes binding) and record
what it sees: the driver of tests/test_mavsdk.py, run as its own process (the C library's threads and its
executor calls cannot hang or crash pytest).

    python tests/mavsdk_flight.py --url udpin://127.0.0.1:PORT --scenario full|land --out FILE.json

It prints nothing to stdout but writes one JSON object to ``--out``: ``steps`` (each call, its result or
``ActionError`` name, wall seconds), ``modes`` / ``landed`` (every flight mode / landed state MAVSDK reported,
with the wall time since the connection), ``samples`` (named snapshots), ``alt`` (relative altitude samples),
``progress`` (mission progress), ``statustext`` and ``error`` (the first failure, with its traceback), then
exits with ``os._exit`` (an executor thread stuck in the C library cannot hold the process).

Every await has a time-out. Assertions live in the test; this script only stops at the first failure.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import sys
import time
import traceback

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

CALL_S = 10.0          # wall time-out of one MAVSDK call (MAVSDK's own command time-out and retries are shorter)
# Wall seconds allowed per simulated second of a phase: lockstep runs the pair at 2x (a loaded machine) to 20x
# (an idle one) real time (SITL --report-json realtime_factor, measured); 1.0 allows down to real time.
SIM_S = 1.0


class Failed(Exception):
    pass


class Flight:
    def __init__(self, url: str, out: str):
        self.url, self.out = url, out
        self.t0 = time.monotonic()
        self.rec: dict = {"url": url, "steps": [], "modes": [], "landed": [], "armed": [], "alt": [],
                          "progress": [], "statustext": [], "samples": {}, "error": None}
        self.mode = self.landed = None
        self.is_armed = None
        self.rel_alt = float("nan")
        self.tasks: list[asyncio.Task] = []

    def now(self) -> float:
        return round(time.monotonic() - self.t0, 3)

    # ------------------------------------------------------------------ calls and waits
    async def call(self, name: str, coro, timeout: float = CALL_S, expect_error: bool = False):
        """Await one MAVSDK call; record its result. An ActionError is recorded (as its result's name) and
        re-raised unless ``expect_error``."""
        t = time.monotonic()
        entry = {"step": name, "t": self.now()}
        self.rec["steps"].append(entry)
        try:
            res = await asyncio.wait_for(coro, timeout)
        except ActionError as e:
            entry.update(result=e.result.name, wall_s=round(time.monotonic() - t, 3))
            if expect_error:
                return e.result.name
            raise Failed(f"{name}: ActionError {e}") from e
        except asyncio.TimeoutError:
            entry.update(result="TIMEOUT(wait_for)", wall_s=round(time.monotonic() - t, 3))
            raise Failed(f"{name}: no answer within {timeout} s (asyncio.wait_for)") from None
        entry.update(result="OK" if res is None else _jsonable(res), wall_s=round(time.monotonic() - t, 3))
        return res

    async def until(self, what: str, pred, timeout: float):
        """Poll ``pred()`` (the values the subscriptions keep) every 20 ms; record the wall seconds it took."""
        t = time.monotonic()
        while not pred():
            if time.monotonic() - t > timeout:
                self.rec["steps"].append({"wait": what, "t": self.now(), "result": "TIMEOUT",
                                          "mode": _name(self.mode), "landed": _name(self.landed),
                                          "armed": self.is_armed, "rel_alt": _f(self.rel_alt)})
                raise Failed(f"waiting for {what}: not within {timeout} s (mode {_name(self.mode)}, landed "
                             f"{_name(self.landed)}, armed {self.is_armed}, rel_alt {self.rel_alt:.2f})")
            await asyncio.sleep(0.02)
        self.rec["steps"].append({"wait": what, "t": self.now(), "result": "OK",
                                  "wall_s": round(time.monotonic() - t, 3), "rel_alt": _f(self.rel_alt)})

    def sample(self, name: str, **values):
        self.rec["samples"][name] = {"t": self.now(), **{k: _jsonable(v) for k, v in values.items()}}

    # ------------------------------------------------------------------ background subscriptions
    def watch(self, telemetry: TelemetryAsync, mission: MissionAsync):
        async def modes():
            async for m in telemetry.subscribe_flight_mode():
                if m != self.mode:
                    self.rec["modes"].append([self.now(), m.name])
                self.mode = m

        async def landed():
            async for s in telemetry.subscribe_landed_state():
                if s != self.landed:
                    self.rec["landed"].append([self.now(), s.name])
                self.landed = s

        async def armed():
            async for a in telemetry.subscribe_armed():
                if a != self.is_armed:
                    self.rec["armed"].append([self.now(), a])
                self.is_armed = a

        async def position():
            last = -1.0
            async for p in telemetry.subscribe_position():
                self.rel_alt = p.relative_altitude_m
                if time.monotonic() - last >= 0.05:
                    last = time.monotonic()
                    self.rec["alt"].append([self.now(), _f(p.relative_altitude_m), p.latitude_deg,
                                            p.longitude_deg, _f(p.absolute_altitude_m)])

        async def progress():
            async for p in mission.subscribe_mission_progress():
                self.rec["progress"].append([self.now(), p.current, p.total])

        async def statustext():
            async for s in telemetry.subscribe_status_text():
                self.rec["statustext"].append([self.now(), s.type.name, s.text])

        self.tasks = [asyncio.create_task(f()) for f in (modes, landed, armed, position, progress, statustext)]

    async def unwatch(self):
        for t in self.tasks:
            t.cancel()
        await asyncio.wait_for(asyncio.gather(*self.tasks, return_exceptions=True), 5)

    # ------------------------------------------------------------------ the flights
    async def rates(self, telemetry: TelemetryAsync):
        """The autopilot paces its streams by the wall clock (EXTENDED_SYS_STATE 1 Hz, GLOBAL_POSITION_INT 5 Hz),
        so in lockstep at ~10x real time MAVSDK would see the landed state once per ~10 simulated seconds: ask
        for more (MAVSDK's SET_MESSAGE_INTERVAL)."""
        await self.call("set_rate_landed_state(10)", telemetry.set_rate_landed_state(10.0))
        await self.call("set_rate_position(20)", telemetry.set_rate_position(20.0))

    async def preflight(self, telemetry: TelemetryAsync, action: ActionAsync):
        """Health all OK, home known, READY / ON_GROUND / disarmed / not in air."""
        t = time.monotonic()
        while True:
            h = await asyncio.wait_for(telemetry.health(), CALL_S)
            home_ok = h.is_home_position_ok
            if (h.is_armable and home_ok and h.is_global_position_ok and h.is_local_position_ok
                    and self.mode is not None and self.landed is not None and self.is_armed is not None):
                break
            if time.monotonic() - t > 20:
                self.sample("health_timeout", health=h)
                raise Failed(f"health not all OK within 20 s: {vars(h)}")
            await asyncio.sleep(0.05)
        self.rec["steps"].append({"wait": "health all OK", "t": self.now(), "result": "OK",
                                  "wall_s": round(time.monotonic() - t, 3)})
        self.sample("preflight",
                    health=await asyncio.wait_for(telemetry.health(), CALL_S),
                    health_all_ok=await asyncio.wait_for(telemetry.health_all_ok(), CALL_S),
                    home=await asyncio.wait_for(telemetry.home(), CALL_S),
                    position=await asyncio.wait_for(telemetry.position(), CALL_S),
                    battery=await asyncio.wait_for(telemetry.battery(), CALL_S),
                    flight_mode=await asyncio.wait_for(telemetry.flight_mode(), CALL_S),
                    landed_state=await asyncio.wait_for(telemetry.landed_state(), CALL_S),
                    in_air=await asyncio.wait_for(telemetry.in_air(), CALL_S),
                    armed=await asyncio.wait_for(telemetry.armed(), CALL_S))

    async def takeoff(self, telemetry, action, alt: float, timeout: float):
        await self.call("set_takeoff_altitude", action.set_takeoff_altitude(alt))
        self.sample("takeoff_altitude", value=await self.call("get_takeoff_altitude", action.get_takeoff_altitude()))
        await self.call("arm", action.arm())
        await self.call("takeoff", action.takeoff())
        await self.until("flight mode TAKEOFF", lambda: _name(self.mode) == "TAKEOFF", 5)
        await self.until("HOLD after the take-off", lambda: _name(self.mode) == "HOLD", timeout)
        await asyncio.sleep(1.0)            # 1 wall s (2-20 simulated s in lockstep): hover samples for the test
        self.sample("after_takeoff", rel_alt=self.rel_alt, flight_mode=self.mode, landed=self.landed,
                    in_air=await asyncio.wait_for(telemetry.in_air(), CALL_S),
                    battery=await asyncio.wait_for(telemetry.battery(), CALL_S))

    async def full(self, system, leg_m: float, alt: float):
        telemetry, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        await self.rates(telemetry)
        self.watch(telemetry, mission)
        await self.preflight(telemetry, action)
        home = self.rec["samples"]["preflight"]["home"]
        lat0, lon0 = home["latitude_deg"], home["longitude_deg"]
        await self.takeoff(telemetry, action, alt, SIM_S * 30)

        # A 2-waypoint plan: a leg of leg_m north and back to above home, 1 m acceptance (not fly-through).
        dlat = leg_m / 111_320.0
        plan = MissionPlan([
            MissionItem(latitude_deg=lat0 + dlat, longitude_deg=lon0, relative_altitude_m=alt, speed_m_s=1.0,
                        is_fly_through=False),
            MissionItem(latitude_deg=lat0, longitude_deg=lon0, relative_altitude_m=alt, is_fly_through=False),
        ])
        await self.call("upload_mission", mission.upload_mission(plan))
        await self.call("start_mission", mission.start_mission())
        await self.until("flight mode MISSION", lambda: _name(self.mode) == "MISSION", 5)
        await self.until("mission progress current == total",
                         lambda: bool(self.rec["progress"]) and self.rec["progress"][-1][1] == self.rec["progress"][-1][2]
                         and self.rec["progress"][-1][2] > 0, SIM_S * 60)
        self.sample("mission_end", finished=await self.call("is_mission_finished", mission.is_mission_finished()),
                    rel_alt=self.rel_alt, flight_mode=self.mode)
        far = max((math.hypot((a[2] - lat0) * 111_320.0, (a[3] - lon0) * 111_320.0 * math.cos(math.radians(lat0)))
                   for a in self.rec["alt"]), default=float("nan"))
        self.sample("mission_max_distance_m", value=far)

        await self.call("hold", action.hold())
        await self.until("flight mode HOLD", lambda: _name(self.mode) == "HOLD", 5)
        self.sample("disarm_in_air", result=await self.call("disarm in the air", action.disarm(), expect_error=True),
                    armed=self.is_armed)

        await self.call("return_to_launch", action.return_to_launch())
        await self.until("flight mode RETURN_TO_LAUNCH", lambda: _name(self.mode) == "RETURN_TO_LAUNCH", 5)
        await self.until("landed_state LANDING", lambda: _name(self.landed) == "LANDING", SIM_S * 40)
        self.sample("landing_starts", rel_alt=self.rel_alt, flight_mode=self.mode)
        await self.until("landed_state ON_GROUND", lambda: _name(self.landed) == "ON_GROUND", SIM_S * 60)
        await self.until("disarmed", lambda: self.is_armed is False, SIM_S * 5)
        await self.until("flight mode READY", lambda: _name(self.mode) == "READY", 5)
        self.sample("after_rtl", rel_alt=self.rel_alt, position=await asyncio.wait_for(telemetry.position(), CALL_S),
                    in_air=await asyncio.wait_for(telemetry.in_air(), CALL_S),
                    battery=await asyncio.wait_for(telemetry.battery(), CALL_S))
        await self.unwatch()

    async def land(self, system, alt: float):
        telemetry, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        await self.rates(telemetry)
        self.watch(telemetry, mission)
        await self.preflight(telemetry, action)
        await self.takeoff(telemetry, action, alt, SIM_S * 30)
        self.sample("disarm_in_air", result=await self.call("disarm in the air", action.disarm(), expect_error=True),
                    armed=self.is_armed)
        await self.call("land", action.land())
        await self.until("flight mode LAND", lambda: _name(self.mode) == "LAND", 5)
        await self.until("landed_state LANDING", lambda: _name(self.landed) == "LANDING", 5)
        self.sample("disarm_landing", result=await self.call("disarm while landing", action.disarm(),
                                                             expect_error=True), armed=self.is_armed,
                    rel_alt=self.rel_alt)
        await self.until("landed_state ON_GROUND", lambda: _name(self.landed) == "ON_GROUND", SIM_S * 60)
        await self.until("disarmed", lambda: self.is_armed is False, SIM_S * 5)
        await self.until("flight mode READY", lambda: _name(self.mode) == "READY", 5)
        self.sample("after_land", rel_alt=self.rel_alt,
                    in_air=await asyncio.wait_for(telemetry.in_air(), CALL_S))
        # On the ground a disarm is accepted: arm (no take-off) and disarm at once (well inside the autopilot's
        # DISARM_PRFLT_S = 10 simulated s, ~1 wall s in lockstep).
        await self.call("arm on the ground", action.arm())
        await self.until("armed", lambda: self.is_armed is True, 5)
        self.sample("disarm_on_ground", result=await self.call("disarm on the ground", action.disarm(),
                                                               expect_error=True))
        await self.until("disarmed again", lambda: self.is_armed is False, 5)
        await self.unwatch()

    async def run(self, args) -> int:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        mavsdk = Mavsdk(config)
        try:
            self.rec["mavsdk_version"] = await asyncio.wait_for(mavsdk.version(), CALL_S)
            await asyncio.wait_for(mavsdk.add_any_connection(self.url), CALL_S)
            system = await asyncio.wait_for(mavsdk.first_autopilot(timeout_s=20.0), 25.0)
            if system is None:
                raise Failed("no autopilot discovered within 20 s")
            self.rec["discovered_s"] = self.now()
            self.rec["system"] = {"sysid": await asyncio.wait_for(system.get_system_id(), CALL_S),
                                  "autopilot": (await asyncio.wait_for(system.autopilot_type(), CALL_S)).name,
                                  "vehicle": (await asyncio.wait_for(system.vehicle_type(), CALL_S)).name}
            if args.scenario == "full":
                await self.full(system, args.leg, args.alt)
            else:
                await self.land(system, args.alt)
            return 0
        except Failed as e:
            self.rec["error"] = str(e)
            return 1
        except Exception as e:          # noqa: BLE001 - recorded for the test's message
            self.rec["error"] = f"{type(e).__name__}: {e}\n{traceback.format_exc()}"
            return 1
        finally:
            self.rec["wall_s"] = self.now()
            with open(self.out, "w") as f:
                json.dump(self.rec, f, indent=1)
            try:
                mavsdk.destroy()
            except Exception:           # noqa: BLE001
                pass


def _name(v):
    return getattr(v, "name", v)


def _f(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else round(float(x), 4)


def _jsonable(v):
    if hasattr(v, "name") and hasattr(v, "value"):
        return v.name
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "__dict__"):
        return {k: _jsonable(x) for k, x in vars(v).items()}
    return repr(v)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", required=True)
    ap.add_argument("--scenario", choices=("full", "land"), default="full")
    ap.add_argument("--alt", type=float, default=5.0)
    ap.add_argument("--leg", type=float, default=2.0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    loop = asyncio.new_event_loop()     # not asyncio.run: its executor shutdown would wait for stuck threads
    code = loop.run_until_complete(Flight(args.url, args.out).run(args))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    main()
