"""The rehearsal's figure: the flown against the planned altitude profile over the terrain (matplotlib).

Imported only by :func:`rehearsal_profile_png` callers (``gcsplan rehearse --plot``), so that
the rest of gcsplan never loads matplotlib.  Object-oriented API on an Agg canvas: no
global pyplot state, no display needed.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..atomicio import write_bytes_atomic
from .run import RehearsalResult

__all__ = ["rehearsal_profile_figure", "rehearsal_profile_png", "write_rehearsal_plot"]


def rehearsal_profile_figure(result: RehearsalResult, *, title: str = "") -> Figure:
    """Altitude (m AMSL) against distance along the flown track (km): terrain, terrain + requested clearance,
    the plan's altitude on the leg flown, the flown altitude, and the lowest clearance marked."""
    fig = Figure(figsize=(9.0, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    d_km = result.distance_m / 1000.0
    terrain = result.terrain_m
    ax.fill_between(d_km, np.nanmin(terrain) - 20.0 if np.isfinite(terrain).any() else 0.0, terrain,
                    color="#c8b79a", alpha=0.8, label="terrain", where=np.isfinite(terrain))
    ax.plot(d_km, terrain + result.requested_clearance_m, color="#8c6d46", lw=0.9, ls="--",
            label=f"terrain + {result.requested_clearance_m:g} m requested")
    ax.plot(d_km, result.planned_amsl_m, color="#1f77b4", lw=1.4, label="planned (leg flown)")
    ax.plot(d_km, result.track.amsl_m, color="#d62728", lw=1.2, label="flown (SITL)")
    if result.minimum is not None:
        m = result.minimum
        ax.plot([m.distance_m / 1000.0], [m.amsl_m], "kv", ms=7,
                label=f"lowest clearance {m.clearance_m:.1f} m at {m.distance_m / 1000.0:.2f} km")
    ax.set_xlabel("distance along the flown track (km)")
    ax.set_ylabel("altitude (m AMSL)")
    reached = sum(1 for w in result.waypoints if w in result.reached)
    ax.set_title(title or f"rehearsal: {reached}/{len(result.waypoints)} waypoints reached, "
                          f"{100 * result.fraction_below:.0f} % of the flight below the requested clearance")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def rehearsal_profile_png(result: RehearsalResult) -> bytes:
    """The figure as PNG bytes."""
    buffer = io.BytesIO()
    rehearsal_profile_figure(result).savefig(buffer, format="png")
    return buffer.getvalue()


def write_rehearsal_plot(result: RehearsalResult, path: str | os.PathLike[str]) -> Path:
    """Write the figure as a PNG to ``path`` (atomically) and return the path."""
    return write_bytes_atomic(path, rehearsal_profile_png(result))
