"""Trajectory plots drawn like the paper's Fig. 6 (target dashed, trajectory, reference crosses,
start square), in millimetres in the tank frame."""

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .units import m_to_mm  # noqa: E402


def plot_run(filename, path_m, trajectory_m, references_m=(), title='', tank_size_m=0.6):
    """path (M, >=2), trajectory (K, >=2) incl. the start as its first row, references (R, >=2), in m."""
    path = m_to_mm(np.asarray(path_m, float)[:, :2])
    traj = m_to_mm(np.asarray(trajectory_m, float)[:, :2])
    fig, ax = plt.subplots(figsize=(5, 5), dpi=120)
    ax.plot(path[:, 0], path[:, 1], 'k--', lw=1.2, label='target path')
    ax.plot(traj[:, 0], traj[:, 1], '-', color='tab:red', lw=1.5, marker='.', ms=4, label='robot after each step')
    if len(references_m):
        ref = m_to_mm(np.asarray(references_m, float)[:, :2])
        ax.plot(ref[:, 0], ref[:, 1], 'x', color='tab:orange', ms=6, label='reference point')
    ax.plot(traj[0, 0], traj[0, 1], 's', color='tab:green', ms=8, label='start')
    _finish_tank_plot(fig, ax, filename, title, tank_size_m)


def _finish_tank_plot(fig, ax, filename, title, tank_size_m):
    """The tank in mm, equal axes, legend, title; save and close."""
    size = m_to_mm(tank_size_m)
    ax.set_xlim(0, size)
    ax.set_ylim(0, size)
    ax.set_aspect('equal')
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.grid(alpha=0.3)
    ax.legend(loc='lower left', fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(filename)
    plt.close(fig)


def plot_compare(filename, path_m, trajectories_m, title='', tank_size_m=0.6):
    """Several trajectories (label -> (K, >=2) in m, start first) over the dashed target path."""
    path = m_to_mm(np.asarray(path_m, float)[:, :2])
    fig, ax = plt.subplots(figsize=(5, 5), dpi=120)
    ax.plot(path[:, 0], path[:, 1], 'k--', lw=1.2, label='target path')
    for label, traj in trajectories_m.items():
        t = m_to_mm(np.asarray(traj, float)[:, :2])
        ax.plot(t[:, 0], t[:, 1], '-', marker='.', ms=3, lw=1.2, label=label)
    first = m_to_mm(np.asarray(next(iter(trajectories_m.values())), float)[0, :2])
    ax.plot(first[0], first[1], 's', color='tab:green', ms=8, label='start')
    _finish_tank_plot(fig, ax, filename, title, tank_size_m)


def plot_rmse_scatter(filename, reference, others, reference_label, title=''):
    """Per-start RMSE of other controllers (label -> list) against a reference controller's (list)."""
    fig, ax = plt.subplots(figsize=(5, 4.5), dpi=120)
    ref = np.asarray(reference, float)
    top = max([ref.max()] + [max(v) for v in others.values()]) * 1.05
    ax.plot([0, top], [0, top], 'k-', lw=0.8, label='equal')
    ax.plot([0, top / 1.5], [0, top], 'k:', lw=0.8, label='1.5 x')
    for (label, values), marker in zip(others.items(), 'ox^sv'):
        ax.plot(ref, values, marker, ms=5, alpha=0.7, label=label, linestyle='none')
    ax.set_xlabel(f'{reference_label} RMSE [mm]')
    ax.set_ylabel('RMSE [mm]')
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(filename)
    plt.close(fig)
