"""The 2D risk-optimal planner of the seed's section III (see :mod:`gcsplan.planner.solve`).

:mod:`~gcsplan.planner.problem` holds the problem and its admissible lengths,
:mod:`~gcsplan.planner.bvp` the maximum-principle BVP (20)-(23),
:mod:`~gcsplan.planner.globalinit` the grid geodesics and homotopy classes that start it,
:mod:`~gcsplan.planner.polish` the polyline refinement of the classes the BVP does not settle,
:mod:`~gcsplan.planner.solve` Proposition 1's sweep and the choice of the path.
"""

from .problem import (
    PlanningProblem,
    admissible_length_range,
    admissible_speed_range,
    fastest_speed,
    length_bounds,
    problem_from_scenario,
)
from .solve import (
    ActiveBound,
    Candidate,
    PathPlan,
    PlannerOptions,
    SpeedRisk,
    SweepSample,
    line_integral_of_polyline,
    plan_path,
)

__all__ = [
    "PlanningProblem",
    "admissible_length_range",
    "admissible_speed_range",
    "fastest_speed",
    "length_bounds",
    "problem_from_scenario",
    "ActiveBound",
    "Candidate",
    "PathPlan",
    "PlannerOptions",
    "SpeedRisk",
    "SweepSample",
    "line_integral_of_polyline",
    "plan_path",
]
