# SPDX-License-Identifier: Apache-2.0
"""The eq. (6) solver: convergence, the closed-form cases, and the optimal_map executable."""
from pathlib import Path
import subprocess

import numpy as np
import pytest
from rov_teleop_mapping.map_solver import (
    Candidate,
    dist_to_orthogonal,
    intuitive_optimality,
    physical_gain,
    Scales,
    solve,
    straight_line_expectation,
    Task,
    Weights,
)
from rov_teleop_mapping.optimal_map import default_task_file, load_tasks, parse_task
import torch

pytestmark = [pytest.mark.unit, pytest.mark.timeout(240)]
torch.set_num_threads(1)
SMALL = [Task((0.0, 0.0, 0.0, 0.0), (2.0, 1.0, 0.8, 0.5), 8.0),
         Task((0.0, 0.0, 0.0, 1.0), (1.5, -1.0, -0.6, 0.5), 8.0)]


@pytest.mark.unit
def test_dist_to_orthogonal_matches_polar_decomposition():
    rng = np.random.default_rng(3)
    g = rng.standard_normal((2, 2))
    u, _, vt = np.linalg.svd(g)
    expected = np.linalg.norm(g - u @ vt)
    assert float(dist_to_orthogonal(torch.tensor(g))) == pytest.approx(expected, rel=1e-6)
    rot = torch.tensor([[0.6, -0.8], [0.8, 0.6]], dtype=torch.float64)
    assert float(dist_to_orthogonal(rot)) == pytest.approx(0.0, abs=1e-5)


@pytest.mark.unit
def test_straight_line_matches_closed_form():
    task = Task((0.0, 0.0, 0.0, 0.0), (3.0, 0.0, 0.0, 0.0), 10.0)
    weights = Weights(alpha=2.0, beta=1.0, gamma=0.5, delta=1.0)
    # 200 iterations: within 4e-5 of the closed form on seeds 0-7 (the bound is 1 %).
    result = solve([task], weights, candidates=[Candidate('intuitive', np.eye(3))],
                   steps=20, iterations=200, lr=0.05)
    travelled = result.by_name('intuitive').trajectories[0, -1, 0]
    expected = straight_line_expectation(3.0, 10.0, weights, Scales())
    assert 0.0 < expected < 3.0
    assert travelled == pytest.approx(expected, rel=0.01)
    assert result.converged


@pytest.mark.unit
def test_intuitive_map_optimal_exactly_above_the_critical_delta():
    weights = Weights(delta=1.0)
    # Iterations as few as the bounds allow with wide margins, on seeds 0-7: dist_o2 at
    # most 0.0004 (bound 0.02), intuitive/optimum at most 1.000 (1.005); below, dist_o2
    # 0.5 (0.05), singular values from 1.14 (0.99), optimum/intuitive 0.80 (0.99).
    probe = solve(SMALL, weights, candidates=[Candidate('intuitive', np.eye(3))],
                  steps=20, iterations=200)
    critical = intuitive_optimality(probe.by_name('intuitive'), SMALL, weights).critical_delta
    assert critical > 0.0
    above = solve(SMALL, Weights(delta=1.5 * critical), steps=20, iterations=300, seed=1)
    opt, intuitive = above.by_name('optimum'), above.by_name('intuitive')
    assert opt.dist_o2 < 0.02                       # the optimum is orthogonal
    assert intuitive.total <= opt.total * 1.005     # and the intuitive map is as good
    below = solve(SMALL, Weights(delta=0.3 * critical), steps=20, iterations=300, seed=1)
    opt_b = below.by_name('optimum')
    assert opt_b.dist_o2 > 0.05 and np.all(opt_b.singular_values > 0.99)   # it stretches
    assert opt_b.total < below.by_name('intuitive').total * 0.99


@pytest.mark.unit
def test_permuted_ties_and_perturbed_loses_with_isotropic_m():
    # 200 iterations, seeds 0-7: permuted within 6e-5 of intuitive, perturbed at least
    # 2.4 times it, scaled 0.5 9.5 times.
    result = solve(SMALL, Weights(delta=30.0), steps=20, iterations=200)
    intuitive = result.by_name('intuitive').total
    permuted = result.by_name('permuted (head yaw drives v, stick drives yaw)').total
    assert permuted == pytest.approx(intuitive, rel=1e-3)
    assert result.by_name('perturbed').total > intuitive * 1.02
    assert result.by_name('scaled 0.5').total > intuitive * 1.2


@pytest.mark.unit
def test_anisotropic_m_breaks_the_rotation_tie():
    weights = Weights(delta=30.0, m=np.diag([4.0, 1.0, 1.0]))
    probe = solve(SMALL, weights, candidates=[Candidate('intuitive', np.eye(3))],
                  steps=20, iterations=200)     # 1.21-1.22 on seeds 0-7
    check = intuitive_optimality(probe.by_name('intuitive'), SMALL, weights)
    assert check.rotation_gradient > 1e-3


@pytest.mark.unit
def test_physical_gain_of_identity_is_the_node_default():
    from rov_teleop_mapping.mapping_core import MappingConfig
    a_half = np.array([0.5, 0.6, 1.0, 1.0, 0.5])
    u_half = np.array([np.pi / 4, 0.6, 0.5, 0.3, 1.0])
    g = physical_gain(np.eye(3), a_half, u_half)
    assert np.allclose(g.reshape(-1), MappingConfig().gain)


@pytest.mark.unit
def test_task_parsing_and_default_file():
    task = parse_task('0,0,0:1,2,0.5:4')
    assert task.goal == (1.0, 2.0, 0.5, 0.0) and task.duration == 4.0
    assert len(load_tasks(default_task_file())) >= 3


@pytest.mark.e2e
def test_executable_prints_terms_and_writes_the_plot(tmp_path):
    from ament_index_python.packages import get_package_prefix
    exe = Path(get_package_prefix('rov_teleop_mapping')) / 'lib' / 'rov_teleop_mapping'
    help_out = subprocess.run([str(exe / 'optimal_map'), '--help'], capture_output=True,
                              timeout=60)
    assert help_out.returncode == 0 and b'--delta' in help_out.stdout
    png = tmp_path / 'traj.png'
    out = subprocess.run([str(exe / 'optimal_map'), '--task', '0,0,0,0:2,1,0.5,0.5:8',
                          '--steps', '15', '--iterations', '300', '--threads', '1',
                          '--plot', str(png)], capture_output=True, timeout=180, text=True)
    assert out.returncode == 0, out.stderr
    for text in ('optimal G', 'dist(G_drive, O(2))', 'terminal', 'effort', 'path',
                 'permuted', 'perturbed', 'VERDICT', 'critical delta'):
        assert text in out.stdout
    assert png.stat().st_size > 5000 and png.read_bytes()[:4] == b'\x89PNG'
    bad = subprocess.run([str(exe / 'optimal_map'), '--task', 'nonsense'],
                         capture_output=True, timeout=60)
    assert bad.returncode != 0
    negative = subprocess.run([str(exe / 'optimal_map'), '--delta', '-1'], capture_output=True,
                              timeout=60)
    assert negative.returncode != 0 and b'delta' in negative.stderr
