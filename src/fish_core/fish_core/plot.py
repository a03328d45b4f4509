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
