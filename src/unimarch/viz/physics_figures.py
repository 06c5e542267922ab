"""Fig. 8 as the paper draws it, "simulation vs experiment", with a physics run standing in for the experiment.

The paper's Fig. 8 overlays a numerical simulation and the real-time experiment. We have no experiment's
data: the second run is a rigid-body simulation with assumed robot parameters, and the figure says so in
its legend and title, never calling it the paper's data.
"""

from __future__ import annotations

import numpy as np

from ..model.formation import paper_number
from ..sim.result import SimulationResult
from .layout import finish_layout, legend_right, place_grid, suptitle
from .style import pyplot, robot_colors

__all__ = ["fig_simulation_vs_physics", "PHYSICS_LABEL"]

#: What the physics run is, wherever it is drawn.
PHYSICS_LABEL = "physics simulation (MuJoCo, assumed robot parameters; not the paper's experiment)"


def fig_simulation_vs_physics(
    simulation: SimulationResult,
    physics: SimulationResult,
    *,
    radius: float | None = None,
    contacts=(),
    title: str | None = None,
):
    """Both runs' trajectories in the plane: the kinematic simulation solid, the physics run dashed.

    Parameters
    ----------
    simulation, physics : SimulationResult
        The same scenario on kinematic robots and on rigid bodies (a ``PhysicsResult``, or one loaded back).
    radius : float, optional
        The footprint radius: drawn around both robots of the physics run's first body contact.
    contacts : sequence of ((i, j), first_time, total_time)
        The physics run's chassis contacts (``PhysicsResult.contacts``); the first is marked.
    title : str, optional
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        Artists carry gids ``"simulation-R<k>"``, ``"physics-R<k>"``, ``"path"`` and ``"physics-contact"``.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10.0, 5.6))
    colors = robot_colors(simulation.n)
    m = simulation.path[:, 0]
    ax.plot(m[:, 0], m[:, 1], color="black", linestyle=":", linewidth=1.2, label="marching path m(t)", gid="path")
    for k in range(simulation.n):
        name = f"R{paper_number(k)}"
        xy = simulation.states[:, k, :2]
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color=colors[k],
            linewidth=1.6,
            label=f"{name} kinematic simulation",
            gid=f"simulation-{name}",
        )
        pz = physics.states[:, k, :2]
        ax.plot(
            pz[:, 0],
            pz[:, 1],
            color=colors[k],
            linewidth=1.4,
            linestyle="--",
            label=f"{name} {PHYSICS_LABEL}" if k == 0 else f"{name} physics simulation",
            gid=f"physics-{name}",
        )
        ax.plot(xy[0, 0], xy[0, 1], marker="s", markersize=4, color=colors[k], markerfacecolor="white")
    if contacts:
        (i, j), t0, _ = min(contacts, key=lambda c: c[1])
        at = int(np.argmin(np.abs(physics.t - t0)))
        for k in (i, j):
            x, y = physics.states[at, k, :2]
            if radius:
                ax.add_patch(plt.Circle((x, y), radius, fill=False, color=colors[k], linewidth=1.0))
        mid = physics.states[at, [i, j], :2].mean(axis=0)
        pair = f"R{paper_number(i)}-R{paper_number(j)}"
        ax.plot(
            *mid,
            marker="x",
            color="crimson",
            markersize=9,
            markeredgewidth=2,
            linestyle="none",
            gid="physics-contact",
            label=f"physics: {pair} bodies touch (t = {t0:.2f} s)",
        )
    place_grid(fig, 1, 1)
    handles, labels = ax.get_legend_handles_labels()
    legend_right(fig, handles, labels)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    suptitle(fig, title or "Simulation vs physics simulation (assumed robot parameters)")
    finish_layout(fig)
    return fig
