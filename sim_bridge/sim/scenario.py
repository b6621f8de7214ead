"""Scenario files (ARCHITECTURE.md "Scenario file"): YAML -> typed, validated `Scenario`.

| key | type | meaning |
|---|---|---|
| name | string | scenario name |
| vehicle | string | built-in vehicle (`girona500`) or a vehicle YAML, relative to the file |
| vehicle_params | mapping | overrides of single vehicle values (`m11`, `n_rr`, ...) |
| origin | {lat_deg, lon_deg} | EKF origin of local NED |
| initial | {north_m, east_m, down_m, yaw_deg} | start, at rest in the water (down_m >= 0) |
| current | {speed_m_s, direction_deg, variation?} | towards, clockwise from north |
| waypoints_ned_m | [[north, east], ...] or [[north, east, down], ...] | the mission, or: |
| mission | string | a QGC WPL 110 / `.plan` file, relative to the scenario (depths from |
| | | the items' altitudes, docs/MODEL.md §10) |
| guidance | mapping | `companion.core.guidance_params.GuidanceParams` fields |
| limits | {tau_x_n, tau_n_nm} | input saturation |
| autopilot | mapping | `sim_bridge.sim.autopilot.AutopilotGains` fields |
| sim | {step_s, guidance_rate_hz, stop_at_completion, noise_seed} | integration, sensor noise |
| currents | mapping | `companion.core.feasibility.CurrentsParams` (policy, thresholds, estimate) |
| depth | mapping | `companion.core.depth.DepthConfig`: `gain_per_s`, the depth law's gain (1/s) |
| duration_s | number | longest run |
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.core.depth import DepthConfig
from companion.core.feasibility import CurrentsParams, top_speed_m_s
from companion.core.guidance import build_path
from companion.core.guidance_params import GuidanceParams
from companion.errors import ConfigError, MissionError
from companion.typed_yaml import build, load_yaml
from sim_bridge.sim.autopilot import AutopilotGains
from sim_bridge.sim.closedloop import ClosedLoopConfig
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.navnoise import NoiseModel
from sim_bridge.sim.vehicle import MAX_STEP_S, VehicleParams, VehicleState

VEHICLES_DIR = Path(__file__).with_name("vehicles")
#: Smallest physics step a scenario may ask for (s).
MIN_STEP_S = 1e-4
#: Slowest guidance a scenario may ask for (Hz): at least one update per second.
MIN_GUIDANCE_RATE_HZ = 1.0


@dataclass(frozen=True, slots=True)
class OriginSection:
    lat_deg: float
    lon_deg: float

    def __post_init__(self) -> None:
        if not -90.0 < self.lat_deg < 90.0:
            raise ValueError(f"lat_deg must be in (-90, 90), got {self.lat_deg!r}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"lon_deg must be in [-180, 180], got {self.lon_deg!r}")


@dataclass(frozen=True, slots=True)
class InitialSection:
    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.down_m) and self.down_m >= 0.0):
            raise ValueError(f"down_m must be >= 0 (below the surface), got {self.down_m!r}")


@dataclass(frozen=True, slots=True)
class VariationSection:
    speed_amplitude_m_s: float = 0.0
    direction_amplitude_deg: float = 0.0
    period_s: float = 120.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.speed_amplitude_m_s < 0 or self.direction_amplitude_deg < 0:
            raise ValueError("amplitudes must be >= 0")
        if self.period_s <= 0:
            raise ValueError(f"period_s must be > 0, got {self.period_s!r}")


@dataclass(frozen=True, slots=True)
class CurrentSection:
    speed_m_s: float = 0.0
    direction_deg: float = 0.0
    variation: VariationSection | None = None

    def __post_init__(self) -> None:
        if self.speed_m_s < 0:
            raise ValueError(f"speed_m_s must be >= 0, got {self.speed_m_s!r}")

    def model(self) -> CurrentModel:
        v = self.variation or VariationSection()
        return CurrentModel(
            speed_m_s=self.speed_m_s,
            direction_rad=math.radians(self.direction_deg),
            speed_amplitude_m_s=v.speed_amplitude_m_s,
            direction_amplitude_rad=math.radians(v.direction_amplitude_deg),
            period_s=v.period_s,
            seed=v.seed,
        )


@dataclass(frozen=True, slots=True)
class LimitsSection:
    tau_x_n: float | None = None
    tau_n_nm: float | None = None

    def __post_init__(self) -> None:
        for name in ("tau_x_n", "tau_n_nm"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                raise ValueError(f"{name} must be > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class SimSection:
    step_s: float = 0.01
    guidance_rate_hz: float = 20.0
    stop_at_completion: bool = True
    noise_seed: int | None = None

    def __post_init__(self) -> None:
        if self.noise_seed is not None and not (0 <= self.noise_seed < 2**63):
            raise ValueError(
                f"noise_seed must be an integer in [0, 2^63) or null, got {self.noise_seed!r}"
            )
        # Bounds a finite run can use: below MIN_STEP_S a run of minutes is billions of
        # steps; below MIN_GUIDANCE_RATE_HZ the guidance hardly ever runs.
        if not MIN_STEP_S <= self.step_s <= MAX_STEP_S:
            raise ValueError(
                f"step_s must be in [{MIN_STEP_S:g}, {MAX_STEP_S}] s, got {self.step_s!r}"
            )
        if not MIN_GUIDANCE_RATE_HZ <= self.guidance_rate_hz <= 1.0 / self.step_s:
            raise ValueError(
                f"guidance_rate_hz must be in [{MIN_GUIDANCE_RATE_HZ:g}, {1.0 / self.step_s:g}], "
                f"got {self.guidance_rate_hz!r}"
            )


@dataclass(frozen=True, slots=True)
class VehicleFile:
    """A vehicle YAML: VehicleParams' fields plus a name and an `estimates` marker."""

    name: str
    m11: float
    m22: float
    m33: float
    m23: float
    x_u: float
    x_uu: float
    y_v: float
    y_vv: float
    n_r: float
    n_rr: float
    tau_x_max_n: float
    tau_n_max_nm: float
    m_z: float = 290.0
    z_w: float = 40.0
    z_ww: float = 400.0
    tau_z_max_n: float = 150.0
    buoyancy_n: float = 10.0
    estimates: bool = False


@dataclass(frozen=True, slots=True)
class Waypoints:
    """The mission in local NED, with per-waypoint acceptance radius, leg speed and depth
    (`depths_m` empty: no depths, the depth at engagement is held)."""

    points_ne_m: tuple[tuple[float, float], ...]
    acceptance_radii_m: tuple[float | None, ...]
    speeds_m_s: tuple[float | None, ...]
    warnings: tuple[str, ...] = ()
    depths_m: tuple[float, ...] = ()


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    source: Path
    vehicle_name: str
    vehicle: VehicleParams
    origin_lat_deg: float
    origin_lon_deg: float
    initial: VehicleState
    current: CurrentModel
    waypoints: Waypoints
    guidance: GuidanceParams
    gains: AutopilotGains
    sim: SimSection
    duration_s: float
    currents: CurrentsParams = dataclasses.field(default_factory=CurrentsParams)
    depth: DepthConfig = dataclasses.field(default_factory=DepthConfig)

    def with_guidance(self, **changes: Any) -> Scenario:
        """A copy with guidance fields replaced (e.g. `--guidance LAW`, `--no-sideslip`)."""
        try:
            guidance = dataclasses.replace(self.guidance, **changes)
        except ValueError as exc:
            raise ConfigError(f"{self.source}: guidance: {exc}") from None
        return dataclasses.replace(self, guidance=guidance)

    def closed_loop_config(self) -> ClosedLoopConfig:
        return ClosedLoopConfig(
            vehicle=self.vehicle,
            gains=self.gains,
            current=self.current,
            guidance=self.guidance,
            waypoints_ne_m=self.waypoints.points_ne_m,
            acceptance_radii_m=self.waypoints.acceptance_radii_m,
            speeds_m_s=self.waypoints.speeds_m_s,
            depths_m=self.waypoints.depths_m,
            initial=self.initial,
            duration_s=self.duration_s,
            step_s=self.sim.step_s,
            guidance_rate_hz=self.sim.guidance_rate_hz,
            stop_at_completion=self.sim.stop_at_completion,
            noise=None if self.sim.noise_seed is None else NoiseModel(),
            noise_seed=self.sim.noise_seed or 0,
            currents=self.currents,
            depth=self.depth.params(),
        )


def vehicle_guidance_defaults(vehicle: VehicleParams) -> dict[str, float | None]:
    """The guidance values a scenario derives from its vehicle unless its `guidance` sets
    them (docs/MODEL.md §8): the yaw time sqrt(m33 / tau_N_max) of (A1), and
    the top speed through the water, where the surge limit meets the damping
    (X_u u + X_uu u^2 = tau_X_max)."""
    out: dict[str, float | None] = {"yaw_time_s": math.sqrt(vehicle.m33 / vehicle.tau_n_max_nm)}
    try:
        out["water_speed_max_m_s"] = top_speed_m_s(vehicle.x_u, vehicle.x_uu, vehicle.tau_x_max_n)
    except ValueError:
        out["water_speed_max_m_s"] = None  # no damping: no top speed
    return out


_TOP_KEYS = {
    "name",
    "vehicle",
    "vehicle_params",
    "origin",
    "initial",
    "current",
    "waypoints_ned_m",
    "mission",
    "guidance",
    "limits",
    "autopilot",
    "sim",
    "duration_s",
    "currents",
    "depth",
}


def _load_vehicle(spec: Any, base_dir: Path, source: str) -> tuple[str, dict[str, Any]]:
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"{source}: vehicle: expected a built-in name or a file path")
    builtin = VEHICLES_DIR / f"{spec}.yaml"
    path = builtin if builtin.is_file() else (base_dir / spec)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in VEHICLES_DIR.glob("*.yaml")))
        raise ConfigError(
            f"{source}: vehicle: {spec!r} is neither a built-in vehicle ({known}) nor a file"
        )
    vf = build(VehicleFile, load_yaml(path), where="", source=str(path))
    values = {f.name: getattr(vf, f.name) for f in dataclasses.fields(VehicleParams)}
    build(VehicleParams, values, where="", source=str(path))  # the file's own ranges
    return vf.name, values


def _waypoints_from_list(value: Any, source: str) -> Waypoints:
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{source}: waypoints_ned_m: expected a non-empty list of [north, east]")
    points = []
    depths = []
    width = len(value[0]) if isinstance(value[0], (list, tuple)) else 0
    for i, wp in enumerate(value):
        ok = (
            isinstance(wp, (list, tuple))
            and len(wp) == width
            and width in (2, 3)
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in wp)
            and all(math.isfinite(c) for c in wp)
        )
        if not ok:
            raise ConfigError(
                f"{source}: waypoints_ned_m[{i}]: expected [north_m, east_m] or "
                f"[north_m, east_m, down_m] numbers, the same for every waypoint, got {wp!r}"
            )
        points.append((float(wp[0]), float(wp[1])))
        if width == 3:
            if wp[2] < 0:
                raise ConfigError(
                    f"{source}: waypoints_ned_m[{i}]: down_m must be >= 0 (below the "
                    f"surface), got {wp[2]!r}"
                )
            depths.append(float(wp[2]))
    n = len(points)
    return Waypoints(tuple(points), (None,) * n, (None,) * n, depths_m=tuple(depths))


def _waypoints_from_mission(
    spec: Any, base_dir: Path, origin: OriginSection, source: str
) -> Waypoints:
    from companion.missions.files import read_mission
    from companion.missions.waypoints import waypoint_depths, waypoints_ned_from_mission

    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"{source}: mission: expected a file path")
    path = base_dir / spec
    try:
        mission = read_mission(path)  # its errors name the file and line
    except MissionError as exc:
        raise ConfigError(f"{source}: mission: {exc}") from None
    try:
        legs, warnings = waypoints_ned_from_mission(mission, origin.lat_deg, origin.lon_deg)
        depths, depth_warnings = waypoint_depths(mission)
    except MissionError as exc:
        raise ConfigError(f"{source}: mission: {path}: {exc}") from None
    if not legs:
        raise ConfigError(f"{source}: mission: {path} has no waypoints")
    return Waypoints(
        points_ne_m=tuple((n, e) for n, e, _, _ in legs),
        acceptance_radii_m=tuple(r for _, _, r, _ in legs),
        speeds_m_s=tuple(s for _, _, _, s in legs),
        warnings=(*warnings, *depth_warnings),
        depths_m=depths or (),
    )


def _check_path(
    waypoints: Waypoints,
    guidance: GuidanceParams,
    initial: InitialSection,
    key: str,
    source: str,
) -> None:
    """The guidance core's own check that the waypoints form a path under these options
    (`first_leg_from: first_waypoint` needs two), made here so that it names the file."""
    try:
        build_path(
            waypoints.points_ne_m,
            first_leg_from=guidance.first_leg_from,
            vehicle_ne_m=(initial.north_m, initial.east_m),
            acceptance_radii_m=waypoints.acceptance_radii_m,
            speeds_m_s=waypoints.speeds_m_s,
        )
    except ValueError as exc:
        raise ConfigError(f"{source}: {key}: {exc}") from None


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any], source: str) -> None:
    """Set dotted keys (`guidance.r_min_m`, `current.direction_deg`, `duration_s`) in the
    scenario's raw data before validation, so overridden values are checked like the file's.
    """
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node: dict[str, Any] = data
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = {}
                node[part] = child
            if not isinstance(child, dict):
                where = ".".join(parts[: i + 1])
                raise ConfigError(f"{source}: {where}: cannot override inside a non-mapping")
            node = child
        node[parts[-1]] = value


def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario file, with optional dotted-key overrides.

    Raises ConfigError (one line naming the file and key) on bad input.
    """
    p = Path(path)
    source = str(p)
    data = load_yaml(p)
    if overrides:
        apply_overrides(data, overrides, source)
    for key in data:
        if key not in _TOP_KEYS:
            raise ConfigError(
                f"{source}: {key}: unknown key (expected one of {', '.join(sorted(_TOP_KEYS))})"
            )
    base_dir = p.parent
    name = data.get("name", p.stem)
    if not isinstance(name, str):
        raise ConfigError(f"{source}: name: expected a string, got {name!r}")
    vehicle_name, vehicle_values = _load_vehicle(data.get("vehicle", "girona500"), base_dir, source)
    overrides = data.get("vehicle_params") or {}
    if not isinstance(overrides, dict):
        raise ConfigError(f"{source}: vehicle_params: expected a mapping")
    for key in overrides:
        if key not in vehicle_values:
            raise ConfigError(
                f"{source}: vehicle_params.{key}: unknown key (expected one of "
                f"{', '.join(sorted(vehicle_values))})"
            )
    limits = build(LimitsSection, data.get("limits"), where="limits", source=source)
    merged = {**vehicle_values, **overrides}
    if limits.tau_x_n is not None:
        merged["tau_x_max_n"] = limits.tau_x_n
    if limits.tau_n_nm is not None:
        merged["tau_n_max_nm"] = limits.tau_n_nm
    vehicle = build(VehicleParams, merged, where="vehicle_params", source=source)

    if "origin" not in data:
        raise ConfigError(f"{source}: origin: missing required key")
    origin = build(OriginSection, data["origin"], where="origin", source=source)
    initial = build(InitialSection, data.get("initial"), where="initial", source=source)
    current = build(CurrentSection, data.get("current"), where="current", source=source)
    if ("waypoints_ned_m" in data) == ("mission" in data):
        raise ConfigError(
            f"{source}: waypoints_ned_m: give exactly one of waypoints_ned_m or mission"
        )
    if "waypoints_ned_m" in data:
        waypoints = _waypoints_from_list(data["waypoints_ned_m"], source)
    else:
        waypoints = _waypoints_from_mission(data["mission"], base_dir, origin, source)
    guidance_data = data.get("guidance")
    if guidance_data is None or isinstance(guidance_data, dict):
        guidance_data = {**vehicle_guidance_defaults(vehicle), **(guidance_data or {})}
    guidance = build(GuidanceParams, guidance_data, where="guidance", source=source)
    gains = build(AutopilotGains, data.get("autopilot"), where="autopilot", source=source)
    sim = build(SimSection, data.get("sim"), where="sim", source=source)
    currents = build(CurrentsParams, data.get("currents"), where="currents", source=source)
    depth_law = build(DepthConfig, data.get("depth"), where="depth", source=source)
    duration = data.get("duration_s", 200.0)
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not (0 < duration <= 1e6)
    ):
        raise ConfigError(f"{source}: duration_s: expected a number in (0, 1e6], got {duration!r}")
    _check_path(waypoints, guidance, initial, "waypoints_ned_m" if "waypoints_ned_m" in data
                else "mission", source)  # fmt: skip
    return Scenario(
        name=name,
        source=p,
        vehicle_name=vehicle_name,
        vehicle=vehicle,
        origin_lat_deg=origin.lat_deg,
        origin_lon_deg=origin.lon_deg,
        initial=VehicleState(
            north_m=initial.north_m,
            east_m=initial.east_m,
            yaw_rad=math.radians(initial.yaw_deg),
            down_m=initial.down_m,
        ),
        current=current.model(),
        waypoints=waypoints,
        guidance=guidance,
        gains=gains,
        sim=sim,
        duration_s=float(duration),
        currents=currents,
        depth=depth_law,
    )
