"""gcsplan: risk-optimal UAV paths through threat fields, exported as MAVLink missions.

Units, stated once: planar coordinates are metres in a local frame centred on the
scenario's origin (``x`` east, ``y`` north); heights are metres AMSL unless a name
says otherwise (``clearance_m`` is above terrain); latitudes and longitudes are
WGS84 degrees; times are seconds, speeds metres per second, hazard rates per
second.  Point arrays are component-major, ``(2, n)`` or ``(3, n)``.

The public API is what this module exports (``gcsplan.__all__``); the modules
behind it are implementation detail.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import (
    GcsplanError,
    InfeasibleError,
    InputError,
    LinkError,
    LinkTimeoutError,
    MissionFormatError,
    OutOfTerrainError,
    PlanningError,
    RehearsalError,
    RehearsalTimeoutError,
    ScenarioError,
    TerrainDataError,
)

if TYPE_CHECKING:  # what the lazy names below are, for type checkers
    from .altitude_response import AltitudeResponse, PredictedAltitudes, arduplane_response, predict_altitudes
    from .autopilot_limits import (
        AutopilotLimits,
        LimitMismatch,
        capped_vehicle,
        compare_with_scenario,
        fetch_autopilot_limits,
        limits_from_parm_file,
        read_parm_file,
    )
    from .far_field import FarField, FarFieldOptions
    from .feasibility import AltitudeLimits, LimitChange, SpeedSearch, fastest_flyable_speed, limit_changes
    from .flown_clearance import FlownClearance, hold_flown_clearance, predict_flown_clearance
    from .geo import LocalFrame, geodesic_distance_m
    from .geofence import FenceCircle, FencePolygon, FenceReturnPoint, GeoFence, RallyPoint
    from .link import (
        ClearResult,
        Connection,
        DownloadResult,
        HomeCheck,
        HomeMismatchError,
        ItemMismatch,
        LinkOptions,
        MissionResult,
        PymavlinkConnection,
        UploadResult,
        VehicleHome,
        VerifyResult,
        clear_mission,
        download_mission,
        open_connection,
        read_signing_key,
        upload_mission,
        verify_mission,
    )
    from .mission.takeoff import TakeoffCheck, check_takeoff
    from .pipeline import MissionPlan, SpeedChoice, plan_mission
    from .planner import (
        ActiveBound,
        Candidate,
        PathPlan,
        PlannerOptions,
        PlanningProblem,
        SpeedRisk,
        SweepSample,
        plan_path,
        problem_from_scenario,
    )
    from .rehearsal import ClearanceMinimum, FlownTrack, RehearsalResult, rehearse_mission
    from .scenario import (
        AltitudeFrame,
        AltitudePolicy,
        Autopilot,
        EndAction,
        MissionOptions,
        Scenario,
        Vehicle,
        VehicleType,
        load_scenario,
        parse_scenario,
    )
    from .site_threat import RadarLaw, SiteThreat, height_flown_m, risk_3d_along, visible_time_s
    from .terrain import (
        DelaunayTerrain,
        FlatTerrain,
        FunctionTerrain,
        GeographicGridTerrain,
        GridTerrain,
        ProjectedGridTerrain,
        Terrain,
        planning_window_m,
        seed_terrain,
    )
    from .threats import (
        FAR_FIELD_MIN_SOURCES,
        GaussianThreat,
        ModifiedRationalThreat,
        RationalSmoothThreat,
        RationalThreat,
        Threat,
        ThreatField,
        ThreatModel,
    )
    from .trajectory import (
        AltitudeShortfall,
        PathStations,
        ProfileCheck,
        ProfileSmoothing,
        Trajectory,
        TrajectoryOptions,
        altitude_profile,
        check_profile,
        lift_path,
        path_stations,
        trajectory_csv,
        trajectory_from_plan,
        trajectory_summary,
    )

# Every public name but the errors, and the module it lives in: imported on first use
# (PEP 562), so ``import gcsplan`` and ``gcsplan --help`` do not load scipy, pyproj,
# pymavlink or matplotlib.
_LAZY: dict[str, str] = {
    # geo
    "LocalFrame": ".geo",
    "geodesic_distance_m": ".geo",
    # link
    "ClearResult": ".link",
    "Connection": ".link",
    "DownloadResult": ".link",
    "HomeCheck": ".link",
    "HomeMismatchError": ".link",
    "ItemMismatch": ".link",
    "LinkOptions": ".link",
    "MissionResult": ".link",
    "PymavlinkConnection": ".link",
    "UploadResult": ".link",
    "VehicleHome": ".link",
    "VerifyResult": ".link",
    "clear_mission": ".link",
    "download_mission": ".link",
    "open_connection": ".link",
    "read_signing_key": ".link",
    "upload_mission": ".link",
    "verify_mission": ".link",
    # pipeline
    "MissionPlan": ".pipeline",
    "SpeedChoice": ".pipeline",
    "plan_mission": ".pipeline",
    # the autopilot: its limits and its altitude control
    "AutopilotLimits": ".autopilot_limits",
    "LimitMismatch": ".autopilot_limits",
    "capped_vehicle": ".autopilot_limits",
    "compare_with_scenario": ".autopilot_limits",
    "fetch_autopilot_limits": ".autopilot_limits",
    "limits_from_parm_file": ".autopilot_limits",
    "read_parm_file": ".autopilot_limits",
    "AltitudeResponse": ".altitude_response",
    "PredictedAltitudes": ".altitude_response",
    "arduplane_response": ".altitude_response",
    "predict_altitudes": ".altitude_response",
    "FlownClearance": ".flown_clearance",
    "hold_flown_clearance": ".flown_clearance",
    "predict_flown_clearance": ".flown_clearance",
    # sites with line of sight
    "SiteThreat": ".site_threat",
    "RadarLaw": ".site_threat",
    "visible_time_s": ".site_threat",
    "risk_3d_along": ".site_threat",
    "height_flown_m": ".site_threat",
    # rehearsal (SITL)
    "ClearanceMinimum": ".rehearsal",
    "FlownTrack": ".rehearsal",
    "RehearsalResult": ".rehearsal",
    "rehearse_mission": ".rehearsal",
    # planner
    "ActiveBound": ".planner",
    "Candidate": ".planner",
    "PathPlan": ".planner",
    "PlannerOptions": ".planner",
    "PlanningProblem": ".planner",
    "SpeedRisk": ".planner",
    "SweepSample": ".planner",
    "plan_path": ".planner",
    "problem_from_scenario": ".planner",
    # scenario
    "AltitudeFrame": ".scenario",
    "AltitudePolicy": ".scenario",
    "Autopilot": ".scenario",
    "EndAction": ".scenario",
    "MissionOptions": ".scenario",
    "Scenario": ".scenario",
    "Vehicle": ".scenario",
    "VehicleType": ".scenario",
    "load_scenario": ".scenario",
    "parse_scenario": ".scenario",
    # terrain
    "DelaunayTerrain": ".terrain",
    "FlatTerrain": ".terrain",
    "FunctionTerrain": ".terrain",
    "GeographicGridTerrain": ".terrain",
    "GridTerrain": ".terrain",
    "ProjectedGridTerrain": ".terrain",
    "planning_window_m": ".terrain",
    "Terrain": ".terrain",
    "seed_terrain": ".terrain",
    # threats
    "GaussianThreat": ".threats",
    "ModifiedRationalThreat": ".threats",
    "RationalSmoothThreat": ".threats",
    "RationalThreat": ".threats",
    "Threat": ".threats",
    "ThreatField": ".threats",
    "ThreatModel": ".threats",
    "FAR_FIELD_MIN_SOURCES": ".threats",
    "FarField": ".far_field",
    "FarFieldOptions": ".far_field",
    # geofence
    "FenceCircle": ".geofence",
    "FencePolygon": ".geofence",
    "FenceReturnPoint": ".geofence",
    "GeoFence": ".geofence",
    "RallyPoint": ".geofence",
    # feasibility
    "AltitudeLimits": ".feasibility",
    "LimitChange": ".feasibility",
    "SpeedSearch": ".feasibility",
    "fastest_flyable_speed": ".feasibility",
    "limit_changes": ".feasibility",
    # mission.takeoff
    "TakeoffCheck": ".mission.takeoff",
    "check_takeoff": ".mission.takeoff",
    # trajectory
    "AltitudeShortfall": ".trajectory",
    "PathStations": ".trajectory",
    "ProfileCheck": ".trajectory",
    "ProfileSmoothing": ".trajectory",
    "Trajectory": ".trajectory",
    "TrajectoryOptions": ".trajectory",
    "altitude_profile": ".trajectory",
    "check_profile": ".trajectory",
    "lift_path": ".trajectory",
    "path_stations": ".trajectory",
    "trajectory_csv": ".trajectory",
    "trajectory_from_plan": ".trajectory",
    "trajectory_summary": ".trajectory",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'gcsplan' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    loaded = {n for n, v in globals().items() if type(v).__name__ == "module" and not n.startswith("_")}
    return sorted(set(__all__) | loaded)



__all__ = [
    "__version__",
    # errors
    "GcsplanError",
    "InputError",
    "ScenarioError",
    "TerrainDataError",
    "OutOfTerrainError",
    "MissionFormatError",
    "PlanningError",
    "InfeasibleError",
    "LinkError",
    "LinkTimeoutError",
    "RehearsalError",
    "RehearsalTimeoutError",
    # geodesy
    "LocalFrame",
    "geodesic_distance_m",
    # threats
    "ThreatModel",
    "GaussianThreat",
    "RationalThreat",
    "ModifiedRationalThreat",
    "RationalSmoothThreat",
    "Threat",
    "ThreatField",
    "FAR_FIELD_MIN_SOURCES",
    "FarField",
    "FarFieldOptions",
    # terrain
    "Terrain",
    "FunctionTerrain",
    "FlatTerrain",
    "GridTerrain",
    "ProjectedGridTerrain",
    "planning_window_m",
    "GeographicGridTerrain",
    "DelaunayTerrain",
    "seed_terrain",
    # scenario
    "AltitudeFrame",
    "Autopilot",
    "EndAction",
    "Vehicle",
    "AltitudePolicy",
    "MissionOptions",
    "Scenario",
    "load_scenario",
    "parse_scenario",
    # planner
    "PlanningProblem",
    "PlannerOptions",
    "PathPlan",
    "SweepSample",
    "Candidate",
    "SpeedRisk",
    "ActiveBound",
    "plan_path",
    "problem_from_scenario",
    # the whole pipeline: 2D plan, 3D trajectory, mission
    "MissionPlan",
    "plan_mission",
    # trajectory
    "ProfileSmoothing",
    "TrajectoryOptions",
    "Trajectory",
    "altitude_profile",
    "lift_path",
    "path_stations",
    "check_profile",
    "PathStations",
    "ProfileCheck",
    "AltitudeShortfall",
    "AltitudeLimits",
    "LimitChange",
    "SpeedSearch",
    "SpeedChoice",
    "fastest_flyable_speed",
    "limit_changes",
    "check_takeoff",
    "TakeoffCheck",
    "GeoFence",
    "FencePolygon",
    "FenceCircle",
    "FenceReturnPoint",
    "RallyPoint",
    "VehicleType",
    "trajectory_from_plan",
    "trajectory_csv",
    "trajectory_summary",
    # MAVLink link
    "LinkOptions",
    "read_signing_key",
    "Connection",
    "PymavlinkConnection",
    "open_connection",
    "upload_mission",
    "download_mission",
    "clear_mission",
    "verify_mission",
    "UploadResult",
    "DownloadResult",
    "ClearResult",
    "VerifyResult",
    "ItemMismatch",
    "HomeCheck",
    "HomeMismatchError",
    "VehicleHome",
    "MissionResult",
    # rehearsal in SITL
    "rehearse_mission",
    "RehearsalResult",
    "FlownTrack",
    "ClearanceMinimum",
    # the autopilot: its limits and its altitude control
    "AutopilotLimits",
    "LimitMismatch",
    "limits_from_parm_file",
    "read_parm_file",
    "fetch_autopilot_limits",
    "compare_with_scenario",
    "capped_vehicle",
    "AltitudeResponse",
    "PredictedAltitudes",
    "arduplane_response",
    "predict_altitudes",
    "FlownClearance",
    "predict_flown_clearance",
    "hold_flown_clearance",
    # sites with line of sight
    "SiteThreat",
    "RadarLaw",
    "visible_time_s",
    "risk_3d_along",
    "height_flown_m",
]
