# SPDX-License-Identifier: Apache-2.0
"""Benchmark of rov_teleop_mapping: mapping step time and optimal-map solver wall time.

Run: . tools/env.sh && python benchmarks/bench_mapping.py [--iterations N] [--threads T]
Goals: mapping step under 100 us; solver on the default task set under 60 s.
"""
import argparse
import math
import statistics
import time

import numpy as np


def bench_step(repeats: int) -> None:
    from rov_teleop_mapping.action_map import intuitive_gain, LinearMap
    from rov_teleop_mapping.mapping_core import MappingCore

    core = MappingCore()
    q = (0.0, math.sin(-0.15), math.sin(0.1), math.cos(0.15))
    core.set_hand(['hand_openness'], [0.8], 1, 0.0)
    samples = []
    for k in range(repeats):
        t = 0.04 * k
        start = time.perf_counter()
        core.set_head(q, k, t)
        core.set_joy([0.0, 0.5, 0.0, 0.0, -0.2], [0, 0, 0, 0, 1], k, t)
        core.step(t)
        samples.append(time.perf_counter() - start)
        if k % 10 == 0:
            core.set_hand(['hand_openness'], [0.8], k, t)
    samples_us = np.array(samples[100:]) * 1e6
    print(f'mapping step (head + joy input, full step): median {np.median(samples_us):.1f} us, '
          f'p99 {np.percentile(samples_us, 99):.1f} us over {len(samples_us)} steps '
          '(goal < 100 us)')
    m = LinearMap(intuitive_gain([-1] * 5, [1] * 5, [-1] * 5, [1] * 5))
    a = np.full(5, 0.3)
    start = time.perf_counter()
    for _ in range(repeats):
        m.apply(a)
    per_call = (time.perf_counter() - start) / repeats * 1e6
    print(f'core map u = sat(G clip(a)) alone: {per_call:.1f} us')


def bench_solver(iterations: int, steps: int, threads: int) -> None:
    from rov_teleop_mapping.map_solver import solve, Weights
    from rov_teleop_mapping.optimal_map import default_task_file, load_tasks
    import torch

    torch.set_num_threads(threads)
    tasks = load_tasks(default_task_file())
    walls = []
    for _ in range(2):
        result = solve(tasks, Weights(delta=30.0), steps=steps, iterations=iterations)
        walls.append(result.wall_time)
    opt = result.by_name('optimum')
    print(f'optimal_map solver, default task set ({len(tasks)} tasks, {len(result.candidates)} '
          f'maps, {steps} steps, {iterations} iterations, {threads} threads): wall '
          f'{statistics.mean(walls):.1f} s (runs: {", ".join(f"{w:.1f}" for w in walls)}; '
          f'goal < 60 s); optimum dist(G, O(2)) {opt.dist_o2:.4f}, converged '
          f'{result.converged}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=20000)
    parser.add_argument('--iterations', type=int, default=1000)
    parser.add_argument('--steps', type=int, default=30)
    parser.add_argument('--threads', type=int, default=1)
    args = parser.parse_args()
    bench_step(args.repeats)
    bench_solver(args.iterations, args.steps, args.threads)


if __name__ == '__main__':
    main()
