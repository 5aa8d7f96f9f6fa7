"""Matplotlib figures: scenarios, trajectories and lidar fans (paper-figure quality).

All functions draw on a given ``ax`` (or a new one) and return it, so they compose:
``plot_lidar(plot_trajectory(plot_scenario(None, obstacles, start, goal), xy), pose, reading)``.
Conventions follow the simulator: x is north (drawn upwards), y is east (drawn to the right).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Polygon

ISLAND = "#c8b68e"
FLOAT = "#d9822b"
STATIC = "#7a6f5a"


def _ax(ax):
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 7), dpi=150)
    ax.set_aspect("equal")
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    return ax


def plot_scenario(
    ax, obstacles, start=None, goal=None, success_radius: float = 8.0, area=None, title: str | None = None
):
    """Islands and reefs (polygons), buoys and floating blocks (circles; drifting ones in
    orange), the start pose (triangle) and the goal with its success radius."""
    ax = _ax(ax)
    ax.set_facecolor("#e8f1f8")
    cc = np.asarray(obstacles.circle_center)
    cr = np.asarray(obstacles.circle_radius)
    cm = np.asarray(obstacles.circle_mask)
    cmov = np.asarray(obstacles.circle_moving)
    for (x, y), r, m, mov in zip(cc, cr, cm, cmov):
        if m:
            ax.add_patch(Circle((y, x), r, fc=FLOAT if mov else STATIC, ec="k", lw=0.5, zorder=2))
    pv = np.asarray(obstacles.poly_vertices)
    pvm = np.asarray(obstacles.poly_vertex_mask)
    for verts, vm, m, mov in zip(pv, pvm, np.asarray(obstacles.poly_mask), np.asarray(obstacles.poly_moving)):
        if m:
            v = verts[vm]
            ax.add_patch(Polygon(v[:, ::-1], closed=True, fc=FLOAT if mov else ISLAND, ec="k", lw=0.6, zorder=2))
    if start is not None:
        x, y, psi = np.asarray(start, float)
        ax.plot(y, x, "o", color="tab:green", ms=6, zorder=4)
        ax.arrow(y, x, 8 * np.sin(psi), 8 * np.cos(psi), color="tab:green", width=0.8, zorder=4)
        ax.annotate("start", (y, x), textcoords="offset points", xytext=(6, -10), fontsize=8)
    if goal is not None:
        gx, gy = np.asarray(goal, float)
        ax.add_patch(Circle((gy, gx), success_radius, fc="none", ec="tab:red", ls="--", lw=1, zorder=3))
        ax.plot(gy, gx, "*", color="tab:red", ms=12, zorder=4)
        ax.annotate("goal", (gy, gx), textcoords="offset points", xytext=(8, 4), fontsize=8)
    if area is not None:
        x0, x1, y0, y1 = np.asarray(area, float)
        ax.set_xlim(y0, y1)
        ax.set_ylim(x0, x1)
    else:
        ax.autoscale_view()
    if title:
        ax.set_title(title)
    return ax


def plot_trajectory(ax, xy, label: str | None = None, color=None, **kw):
    """A track: ``xy`` [T, 2] world positions (x north, y east)."""
    ax = _ax(ax)
    xy = np.asarray(xy)
    ax.plot(xy[:, 1], xy[:, 0], label=label, color=color, lw=kw.pop("lw", 1.6), zorder=5, **kw)
    if label:
        ax.legend(loc="best", fontsize=8)
    return ax


def plot_lidar(ax, pose, reading, every: int = 1, color="tab:blue"):
    """The lidar fan from ``pose``: rays to their hit point (solid where they hit)."""
    ax = _ax(ax)
    x, y, psi = np.asarray(pose, float)
    ang = psi + np.asarray(reading.angles)
    dist = np.asarray(reading.distance)
    hit = np.asarray(reading.hit)
    for i in range(0, len(ang), every):
        ex, ey = x + dist[i] * np.cos(ang[i]), y + dist[i] * np.sin(ang[i])
        ax.plot([y, ey], [x, ex], color=color, lw=0.4, alpha=0.8 if hit[i] else 0.25, zorder=3)
        if hit[i]:
            ax.plot(ey, ex, ".", color="tab:red", ms=2, zorder=4)
    return ax
