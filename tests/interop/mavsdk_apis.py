"""The two MAVSDK Python APIs behind one small interface, for the flight tests that run on both.

- `native`: mavsdk 4.x, the ctypes binding to libcmavsdk (its asyncio interface, `mavsdk.asyncio`).
- `grpc`:   mavsdk_grpc (the classic MAVSDK-Python API), talking to its bundled mavsdk_server,
            which this module starts itself on a free port.
Both connect with `udpin://0.0.0.0:PORT` on the vehicle's API remote port, as scripts written for
PX4 SITL connect to 14540. After `connect()`, each plugin named at construction is an attribute
(`api.action`, `api.mission`, ...); `api.types(plugin, *names)` gives that API's data classes and
enums (`api.use_types` binds them as attributes); `api.stream(name, plugin)` its subscription. A test module flies one vehicle per API with
`flight_session` and chains its tests with `chain_step`.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import subprocess

import pytest

from conftest import _ACTIVE, Loop, MavClient, Sitl, first_match, free_tcp_port

KINDS = ["native", "grpc"]


def _camel(plugin: str) -> str:
    return "".join(w.capitalize() for w in plugin.split("_"))


class _Api:
    def use_types(self, plugin: str, *names: str) -> None:
        """Make the plugin's data classes and enums attributes (`api.FlightMode`), for either API."""
        for n, t in zip(names, self.types(plugin, *names)):
            setattr(self, n, t)


class NativeApi(_Api):
    """mavsdk 4.x (native, asyncio interface)."""

    name = "native"

    def __init__(self, sitl: Sitl, workdir, plugins: tuple[str, ...]):
        self.sitl = sitl
        self.plugin_names = plugins
        self.mavsdk = None
        self._plugins = []

    async def connect(self) -> None:
        import mavsdk.asyncio as m

        self.mavsdk = m.Mavsdk(m.Configuration.create_with_component_type(m.ComponentType.GROUND_STATION))
        await self.mavsdk.add_any_connection(f"udpin://0.0.0.0:{self.sitl.api_port}")
        system = await self.mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None, "first_autopilot() found no autopilot within 10 s"
        assert await system.get_system_id() == 1
        for p in self.plugin_names:
            cls = getattr(importlib.import_module(f"mavsdk.asyncio.plugins.{p}"), f"{_camel(p)}Async")
            plugin = cls(system)
            setattr(self, p, plugin)
            self._plugins.append(plugin)

    @staticmethod
    def types(plugin: str, *names: str):
        mod = importlib.import_module(f"mavsdk.plugins.{plugin}")
        return tuple(getattr(mod, n) for n in names)

    def stream(self, name: str, plugin: str = "telemetry"):
        return getattr(getattr(self, plugin), f"subscribe_{name}")()

    def mission_item(self, lat, lon, alt, speed, accept, hold):
        (item,) = self.types("mission", "MissionItem")
        return item(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, speed_m_s=speed,
                    is_fly_through=False, loiter_time_s=hold, acceptance_radius_m=accept)

    def mission_plan(self, items):
        (plan,) = self.types("mission", "MissionPlan")
        return plan(mission_items=items)

    def errors(self):
        from mavsdk.exceptions import MavsdkError

        return (MavsdkError,)

    @staticmethod
    def error_result(e: Exception) -> str:
        return e.result.name

    def close(self) -> None:
        for p in self._plugins:
            p.destroy()
        self._plugins = []
        if self.mavsdk is not None:
            self.mavsdk.destroy()
            self.mavsdk = None


class GrpcApi(_Api):
    """mavsdk_grpc with its bundled mavsdk_server on a free TCP port."""

    name = "grpc"

    def __init__(self, sitl: Sitl, workdir, plugins: tuple[str, ...]):
        import mavsdk_grpc

        self.sitl = sitl
        self.plugin_names = plugins
        self.grpc_port = free_tcp_port()
        server = os.path.join(os.path.dirname(mavsdk_grpc.__file__), "bin", "mavsdk_server")
        self.log_path = workdir / "mavsdk_server.log"
        self._log = open(self.log_path, "wb")
        self.server = subprocess.Popen(
            [server, "-p", str(self.grpc_port), f"udpin://0.0.0.0:{sitl.api_port}"],
            stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
        )
        _ACTIVE.append(self)  # its log tail is attached to a failing test's report
        self.system = None

    def log_tail(self, lines: int = 40) -> str:
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])

    async def connect(self) -> None:
        from mavsdk_grpc import System

        # With a server address given, System does not spawn its own mavsdk_server.
        self.system = System(mavsdk_server_address="127.0.0.1", port=self.grpc_port)
        await self.system.connect()
        await first_match(self.system.core.connection_state(), lambda s: s.is_connected, "is_connected")
        for p in self.plugin_names:
            setattr(self, p, getattr(self.system, p))

    @staticmethod
    def types(plugin: str, *names: str):
        mod = importlib.import_module(f"mavsdk_grpc.{plugin}")
        return tuple(getattr(mod, n) for n in names)

    def stream(self, name: str, plugin: str = "telemetry"):
        return getattr(getattr(self, plugin), name)()

    def mission_item(self, lat, lon, alt, speed, accept, hold):
        (item,) = self.types("mission", "MissionItem")
        nan = float("nan")
        return item(lat, lon, alt, speed, False, nan, nan, item.CameraAction.NONE, hold, nan, accept, nan, nan,
                    item.VehicleAction.NONE)

    def mission_plan(self, items):
        (plan,) = self.types("mission", "MissionPlan")
        return plan(items)

    def errors(self):
        return tuple(e for p in self.plugin_names for e in self.types(p, f"{_camel(p)}Error"))

    @staticmethod
    def error_result(e: Exception) -> str:
        return e._result.result.name

    def close(self) -> None:
        if self.server.poll() is None:
            self.server.kill()
        self.server.wait(timeout=10)
        self._log.close()
        if self in _ACTIVE:
            _ACTIVE.remove(self)


@contextlib.contextmanager
def flight_session(kind: str, tmp_path_factory, prefix: str, plugins: tuple[str, ...]):
    """One vehicle, one event loop and one MAVSDK API (not yet connected) for a module's tests."""
    name = f"{prefix}-{kind}"
    workdir = tmp_path_factory.mktemp(name)
    sitl = Sitl(workdir, name).start()
    loop = Loop()
    api = None
    try:
        api = (NativeApi if kind == "native" else GrpcApi)(sitl, workdir, plugins)
        yield {"api": api, "loop": loop, "sitl": sitl, "failed": None}
    finally:
        if api is not None:
            api.close()
        loop.close()
        sitl.stop()


@contextlib.contextmanager
def connected_flight_session(kind: str, tmp_path_factory, prefix: str, plugins: tuple[str, ...]):
    """A [`flight_session`] with its MAVSDK API connected and a pymavlink client on the GCS link
    (`state["gcs"]`) to check the outcome from the other link."""
    with flight_session(kind, tmp_path_factory, prefix, plugins) as state:
        state["gcs"] = MavClient(state["sitl"].gcs_port)
        try:
            state["loop"].run(state["api"].connect(), 30, "connect")
            yield state
        finally:
            state["gcs"].close()


async def wait_armable(api) -> None:
    """Until MAVSDK's health says armable with global and home position."""
    async for h in api.stream("health"):
        if h.is_armable and h.is_global_position_ok and h.is_home_position_ok:
            return


def chain_step(flight: dict, request):
    """Body of a `step` fixture: once a step failed, the later ones fail at once naming it."""
    if flight["failed"]:
        pytest.fail(f"earlier step failed: {flight['failed']}", pytrace=False)
    yield flight
    if getattr(request.node, "rep_call_failed", False):
        flight["failed"] = request.node.name
