# SPDX-License-Identifier: Apache-2.0
"""optimal_map: solve eq. (6) of Padrao et al. and compare the intuitive map with others."""
from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import TYPE_CHECKING

import numpy as np

from rov_teleop_mapping.action_map import (
    DEFAULT_A_MAX,
    DEFAULT_A_MIN,
    DEFAULT_U_MAX,
    DEFAULT_U_MIN,
)

if TYPE_CHECKING:   # torch loads with the solver; --help must stay quick
    from rov_teleop_mapping.map_solver import SolveResult, Task, Weights


def default_task_file() -> Path:
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory('rov_teleop_mapping')) / 'config'
    except (ImportError, LookupError):   # not installed: run from the source tree
        path = Path(__file__).resolve().parent.parent / 'config'
    return path / 'reach_tasks.yaml'


def load_tasks(path: Path) -> list[Task]:
    import yaml

    from rov_teleop_mapping.map_solver import Task
    data = yaml.safe_load(path.read_text())
    tasks = []
    for entry in data.get('tasks', []):
        start, goal = [float(v) for v in entry['start']], [float(v) for v in entry['goal']]
        if len(start) != 4 or len(goal) != 4 or float(entry['duration']) <= 0.0:
            raise ValueError(f'bad task {entry}: start/goal need 4 values, duration > 0')
        tasks.append(Task(tuple(start), tuple(goal), float(entry['duration'])))
    if not tasks:
        raise ValueError(f'no tasks in {path}')
    return tasks


def parse_task(text: str) -> Task:
    """'x0,y0,th0,z0:x1,y1,th1,z1:T' (depth may be left out: 3 values each)."""
    try:
        start_s, goal_s, duration_s = text.split(':')
        start = [float(v) for v in start_s.split(',')]
        goal = [float(v) for v in goal_s.split(',')]
        start += [0.0] * (4 - len(start))
        goal += [0.0] * (4 - len(goal))
        duration = float(duration_s)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f'task {text!r}: {err}') from err
    # Only a good task imports the solver (torch, seconds): a typo is answered at once.
    from rov_teleop_mapping.map_solver import Task
    task = Task(tuple(start[:4]), tuple(goal[:4]), duration)
    if task.duration <= 0.0:
        raise argparse.ArgumentTypeError(f'task {text!r}: duration must be > 0')
    return task


def parse_m(text: str) -> np.ndarray:
    values = [float(v) for v in text.split(',')]
    if len(values) == 3:
        m = np.diag(values)
    elif len(values) == 9:
        m = np.array(values).reshape(3, 3)
    else:
        raise argparse.ArgumentTypeError('M takes 3 (diagonal) or 9 (row-major) values')
    if not np.allclose(m, m.T) or np.linalg.eigvalsh(m).min() < 0.0:
        raise argparse.ArgumentTypeError('M must be symmetric positive semi-definite')
    return m


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description='Solve eq. (6) of Padrao et al. (min over G and a(t) of alpha |x_f - '
        "x(T)|^2 + beta int a'Ma + gamma int |x_dot| + delta dist(G, O(2))) for a set of "
        'reach tasks, and compare the intuitive map with the optimum, permuted and '
        'perturbed maps.')
    p.add_argument('--tasks', type=Path, default=None,
                   help='YAML task file (default: the package config/reach_tasks.yaml)')
    p.add_argument('--task', type=parse_task, action='append', default=None,
                   help="task 'x0,y0,th0,z0:x1,y1,th1,z1:T' (m, rad, depth m, s); repeat; "
                   'replaces the YAML tasks')
    p.add_argument('--alpha', type=float, default=10.0, help='terminal error weight')
    p.add_argument('--beta', type=float, default=1.0, help='operator effort weight')
    p.add_argument('--gamma', type=float, default=0.1, help='path length weight')
    p.add_argument('--delta', type=float, default=30.0, help='dist(G, O(2)) weight')
    p.add_argument('--M', type=parse_m, default=np.eye(3),
                   help='effort metric on normalised (a_yaw, v_o, a_z): 3 or 9 values')
    p.add_argument('--steps', type=int, default=30, help='time steps per task')
    p.add_argument('--iterations', type=int, default=1000, help='Adam iterations')
    p.add_argument('--lr', type=float, default=0.05, help='Adam learning rate')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--threads', type=int, default=1,
                   help='torch threads (1 is fastest for these small tensors)')
    p.add_argument('--plot', default='optimal_map.png',
                   help='trajectory plot (PNG); empty string for none')
    return p


def report(result: SolveResult, tasks: list[Task], weights: Weights) -> list[str]:
    from rov_teleop_mapping.map_solver import intuitive_optimality, physical_gain
    lines = []
    opt = result.by_name('optimum')
    intuitive = result.by_name('intuitive')
    np.set_printoptions(precision=4, suppress=True)
    lines.append(f'{len(tasks)} tasks, {result.iterations} iterations, '
                 f'{result.wall_time:.1f} s, converged: {result.converged} '
                 f'(relative change over the last 10%: {result.final_relative_change:.2e})')
    lines.append('optimal G (normalised motion block; rows u_yaw, v_r, u_z; columns a_yaw, '
                 f'v_o, a_z):\n{opt.gain}')
    lines.append(f'dist(G_drive, O(2)) = {opt.dist_o2:.4f}; singular values of G_drive: '
                 f'{opt.singular_values}')
    g5 = physical_gain(opt.gain, (np.array(DEFAULT_A_MAX) - DEFAULT_A_MIN) / 2.0,
                       (np.array(DEFAULT_U_MAX) - DEFAULT_U_MIN) / 2.0)
    lines.append('as the node parameter gain (physical units, default boxes): ['
                 + ', '.join(f'{v:.4g}' for v in g5.reshape(-1)) + ']')
    lines.append(f'{"map":48s} {"total":>9s} ' + ' '.join(f'{t:>9s}' for t in opt.terms)
                 + f' {"dist O(2)":>9s}')
    for cand in result.candidates:
        lines.append(f'{cand.name:48s} {cand.total:9.4f} '
                     + ' '.join(f'{v:9.4f}' for v in cand.terms.values())
                     + f' {cand.dist_o2:9.4f}')
    check = intuitive_optimality(intuitive, tasks, weights)
    gap = (intuitive.total - opt.total) / max(abs(opt.total), 1e-12)
    lines.append(f'intuitive map cost - optimum: {intuitive.total - opt.total:+.4f} '
                 f'({100 * gap:+.2f} %)')
    lines.append(f'first-order test of G = I: critical delta = {check.critical_delta:.3f} '
                 f'(delta = {weights.delta}); rotation gradient = '
                 f'{check.rotation_gradient:.3g}')
    ties = [c.name for c in result.candidates if c.name not in ('optimum', 'intuitive')
            and abs(c.total - intuitive.total) <= 1e-3 * max(abs(intuitive.total), 1.0)]
    if gap <= 0.01 and weights.delta >= check.critical_delta and check.rotation_gradient < 1e-6:
        lines.append('VERDICT: under these weights the intuitive map is optimal (the optimum '
                     'is orthogonal and costs no less, within 1 %).')
    else:
        why = []
        if weights.delta < check.critical_delta:
            why.append(f'delta {weights.delta} < critical {check.critical_delta:.3f}, so '
                       'stretching G (less operator effort) beats staying orthogonal')
        if check.rotation_gradient >= 1e-6:
            why.append('M is anisotropic, so some rotation of the map lowers the effort')
        if gap > 0.01:
            why.append(f'the optimum found is {100 * gap:.1f} % cheaper')
        lines.append('VERDICT: under these weights the intuitive map is NOT optimal: '
                     + '; '.join(why) + '.')
    if ties:
        lines.append('NOTE: equal cost to the intuitive map: ' + ', '.join(ties) + '. Eq. (6) '
                     "sees G only through a'Ma and dist, so G Q costs the same as G for every "
                     "orthogonal Q with Q M Q' = M (all of O(2) for an isotropic M, the sign "
                     'flips for a diagonal one). The cost cannot prefer the intuitive map over '
                     'those; that preference comes from consistency with the operator '
                     '(Hauser).')
    return lines


def plot(result: SolveResult, tasks: list[Task], path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    shown = ['intuitive', 'optimum', 'perturbed', 'scaled 0.5']
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3.4), squeeze=False)
    for k, (ax, task) in enumerate(zip(axes[0], tasks, strict=True)):
        for name in shown:
            traj = result.by_name(name).trajectories[k]
            ax.plot(traj[:, 0], traj[:, 1], label=name)
        ax.plot(*task.start[:2], 'ko')
        ax.plot(*task.goal[:2], 'r*', markersize=10)
        ax.set_title(f'task {k}: {task.duration:g} s')
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_xlabel('x (m)')
    axes[0][0].set_ylabel('y (m)')
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(args=None) -> int:
    from rov_common.entry import user_args  # rclpy: only where run as a program
    argv = user_args(sys.argv if args is None else args, 'optimal_map')
    parser = build_parser()
    opts = parser.parse_args(argv)
    weights_ok = all(np.isfinite(w) and w >= 0.0
                     for w in (opts.alpha, opts.beta, opts.gamma, opts.delta))
    if not weights_ok or opts.steps < 1 or opts.iterations < 10 or not opts.lr > 0.0:
        parser.error('alpha, beta, gamma, delta must be finite and >= 0, steps >= 1, '
                     'iterations >= 10, lr > 0')
    import torch

    from rov_teleop_mapping.map_solver import Scales, solve, Weights
    torch.set_num_threads(max(1, opts.threads))
    try:
        tasks = opts.task or load_tasks(opts.tasks or default_task_file())
    except (OSError, ValueError, KeyError) as err:
        print(f'optimal_map: cannot load tasks: {err}', file=sys.stderr)
        return 2
    weights = Weights(alpha=opts.alpha, beta=opts.beta, gamma=opts.gamma, delta=opts.delta,
                      m=opts.M)
    result = solve(tasks, weights, Scales(), steps=opts.steps, iterations=opts.iterations,
                   lr=opts.lr, seed=opts.seed)
    print('\n'.join(report(result, tasks, weights)))
    if opts.plot:
        plot(result, tasks, Path(opts.plot))
        print(f'trajectory plot: {opts.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
