# SPDX-License-Identifier: Apache-2.0
"""Numerical solution of eq. (6) of Padrao et al. with torch autograd.

    min over G, a(t):  alpha |x_final - x(T)|^2 + beta int a'Ma dt + gamma int |x_dot| dt
                       + delta dist(G_drive, O(2))
    subject to x_dot = [[cos th, 0], [sin th, 0], [0, 1]] (v, omega), x(0) = x_initial,

plus depth as a decoupled integrator (depth_dot = -u_z). Everything is in coordinates
normalised by the box half-widths, where the paper's intuitive map is the identity:
a_norm in [-1, 1]^3 (a = tanh of the free variable keeps it inside A), u_norm =
clamp(G a_norm, -1, 1) (saturation to U), physical u = u_half * u_norm. G is the motion
block of the 5x5 map in the node's order: rows (u_yaw, v_r, u_z), columns (a_yaw, v_o,
a_z). G_drive is its upper-left 2x2 block; the depth gain g_z is optimised as well,
penalised by delta * ||g_z| - 1| (its distance to O(1)), and the cross terms between
depth and driving are structurally zero. Camera tilt and gripper do not move the vehicle,
so eq. (6) says nothing about their rows; they keep the intuitive diagonal.

Many maps are solved in one batch: each candidate has its own a(t) per task; the free
candidate also optimises G, the others keep G fixed. The loss is the sum, and the
candidates are independent, so one Adam run optimises all of them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import cast

import numpy as np
import torch

TERMS = ('terminal', 'effort', 'path', 'dist')


@dataclass
class Task:
    start: tuple[float, float, float, float]   # x m, y m, heading rad, depth m
    goal: tuple[float, float, float, float]
    duration: float                           # s


@dataclass
class Weights:
    alpha: float = 10.0
    beta: float = 1.0
    gamma: float = 0.1
    delta: float = 1.0
    m: np.ndarray = field(default_factory=lambda: np.eye(3))   # on (a_yaw, v_o, a_z) norm


@dataclass
class Scales:
    """Box half-widths: operator actions are normalised, robot ones physical."""

    yaw_rate: float = 0.6      # rad/s
    forward: float = 0.5       # m/s
    vertical: float = 0.3      # m/s


@dataclass
class Candidate:
    name: str
    gain: np.ndarray           # 3x3 normalised motion block
    free: bool = False


@dataclass
class CandidateResult:
    name: str
    gain: np.ndarray
    terms: dict[str, float]
    total: float
    dist_o2: float
    singular_values: np.ndarray
    trajectories: np.ndarray   # tasks x (steps + 1) x 4 (x, y, th, depth)
    actions: np.ndarray        # tasks x steps x 3 normalised (a_yaw, v_o, a_z)


@dataclass
class SolveResult:
    candidates: list[CandidateResult]
    iterations: int
    converged: bool
    final_relative_change: float
    wall_time: float

    def by_name(self, name: str) -> CandidateResult:
        return next(c for c in self.candidates if c.name == name)


def dist_to_orthogonal(gain: torch.Tensor) -> torch.Tensor:
    """Frobenius distance of each square matrix to the nearest orthogonal one (polar).

    The nearest orthogonal matrix to G = U S V' is U V', so the distance is
    sqrt(sum (s_i - 1)^2); svdvals has a stable gradient even for repeated values.
    For 2x2 (the driving block, every solver iteration) the same value in closed form:
    s1^2 + s2^2 = |G|_F^2 and (s1 + s2)^2 = |G|_F^2 + 2 |det G|. svdvals' backward was
    more than half of each iteration's time.
    """
    if gain.shape[-2:] == (2, 2):
        sq = (gain ** 2).sum((-2, -1))
        det = gain[..., 0, 0] * gain[..., 1, 1] - gain[..., 0, 1] * gain[..., 1, 0]
        s_sum = torch.sqrt(sq + 2.0 * det.abs())
        return torch.sqrt(torch.clamp(sq - 2.0 * s_sum + 2.0, min=0.0) + 1e-12)
    s = torch.linalg.svdvals(gain)
    return torch.sqrt(((s - 1.0) ** 2).sum(-1) + 1e-12)


def default_candidates(seed: int = 0, perturbation: float = 0.3) -> list[Candidate]:
    """Return the free map and the fixed maps it is compared with."""
    rng = np.random.default_rng(seed)
    eye = np.eye(3)
    swap = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    rotated = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    perturbed = eye.copy()
    perturbed[:2, :2] += perturbation * rng.standard_normal((2, 2))
    perturbed[2, 2] += perturbation * rng.standard_normal()
    start = eye.copy()
    start[:2, :2] += perturbation * rng.standard_normal((2, 2))
    return [
        Candidate('optimum', start, free=True),
        Candidate('intuitive', eye),
        Candidate('permuted (head yaw drives v, stick drives yaw)', swap),
        Candidate('yaw sign flipped', np.diag([-1.0, 1.0, 1.0])),
        Candidate('rotated 30 deg', rotated),
        Candidate('perturbed', perturbed),
        Candidate('scaled 0.5', 0.5 * eye),
        Candidate('scaled 2', 2.0 * eye),
    ]


def _structure(gain: torch.Tensor) -> torch.Tensor:
    """Zero the depth/driving cross terms: depth is a decoupled integrator."""
    mask = torch.ones(3, 3, dtype=gain.dtype)
    mask[2, :2] = 0.0
    mask[:2, 2] = 0.0
    return gain * mask


def rollout(gain: torch.Tensor, a: torch.Tensor, starts: torch.Tensor, durations: torch.Tensor,
            scales: Scales) -> tuple[torch.Tensor, torch.Tensor]:
    """Integrate the unicycle plus depth. gain C x 3 x 3, a C x K x N x 3 (normalised).

    Returns (states C x K x (N+1) x 4, physical u C x K x N x 3 as (omega, v, z-up rate)).
    Piecewise-constant u per step; the heading is exact and x, y use the mid-step
    heading, which is second-order accurate.
    """
    # Matmul, not einsum: einsum plans its contraction on every call, which cost about a
    # quarter of each solver iteration on these small tensors.
    u = torch.clamp(a @ gain.transpose(-1, -2)[:, None], -1.0, 1.0)
    u = u * torch.tensor([scales.yaw_rate, scales.forward, scales.vertical], dtype=a.dtype)
    steps = a.shape[2]
    dt = (durations / steps)[None, :, None]
    omega, v, w_up = u[..., 0], u[..., 1], u[..., 2]
    th0 = starts[None, :, 2:3]
    th = th0 + torch.cumsum(omega * dt, dim=-1)
    th_mid = th - omega * dt / 2.0
    x = starts[None, :, 0:1] + torch.cumsum(v * torch.cos(th_mid) * dt, dim=-1)
    y = starts[None, :, 1:2] + torch.cumsum(v * torch.sin(th_mid) * dt, dim=-1)
    depth = starts[None, :, 3:4] - torch.cumsum(w_up * dt, dim=-1)
    states = torch.stack([x, y, th, depth], dim=-1)
    first = starts[None, :, None, :].expand(states.shape[0], -1, 1, -1)
    return torch.cat([first, states], dim=2), u


def cost_terms(gain: torch.Tensor, a: torch.Tensor, tasks_t: dict[str, torch.Tensor],
               weights: Weights, scales: Scales) -> dict[str, torch.Tensor]:
    """Weighted eq. (6) terms per candidate (summed over tasks), each shape C."""
    states, u = rollout(gain, a, tasks_t['start'], tasks_t['duration'], scales)
    final = states[:, :, -1, :]
    goal = tasks_t['goal'][None]
    err_xy = ((final[..., :2] - goal[..., :2]) ** 2).sum(-1)
    d_th = final[..., 2] - goal[..., 2]
    err_th = torch.atan2(torch.sin(d_th), torch.cos(d_th)) ** 2
    err_z = (final[..., 3] - goal[..., 3]) ** 2
    dt = (tasks_t['duration'] / a.shape[2])[None, :, None]
    m = torch.as_tensor(weights.m, dtype=a.dtype)
    effort = (((a @ m) * a).sum(-1) * dt).sum(-1)
    speed = torch.sqrt((u ** 2).sum(-1) + 1e-9)
    path = (speed * dt).sum(-1)
    dist = dist_to_orthogonal(gain[:, :2, :2]) + torch.abs(torch.abs(gain[:, 2, 2]) - 1.0)
    return {'terminal': weights.alpha * (err_xy + err_th + err_z).sum(-1),
            'effort': weights.beta * effort.sum(-1),
            'path': weights.gamma * path.sum(-1),
            'dist': weights.delta * dist}


def solve(tasks: list[Task], weights: Weights | None = None, scales: Scales | None = None,
          candidates: list[Candidate] | None = None, steps: int = 30, iterations: int = 1000,
          lr: float = 0.05, seed: int = 0, tol: float = 1e-4) -> SolveResult:
    """Optimise a(t) for every candidate and G for the free one; return costs per term."""
    import time
    t0 = time.perf_counter()
    weights = weights or Weights()
    scales = scales or Scales()
    candidates = candidates or default_candidates(seed)
    torch.manual_seed(seed)
    dtype = torch.float64
    tasks_t = {'start': torch.tensor([t.start for t in tasks], dtype=dtype),
               'goal': torch.tensor([t.goal for t in tasks], dtype=dtype),
               'duration': torch.tensor([t.duration for t in tasks], dtype=dtype)}
    n_c, n_k = len(candidates), len(tasks)
    fixed = torch.tensor(np.array([c.gain for c in candidates]), dtype=dtype)
    free_mask = torch.tensor([c.free for c in candidates], dtype=dtype)[:, None, None]
    g_free = fixed.clone().requires_grad_(True)
    # Small random start so symmetric tasks do not sit on a saddle of a = 0.
    z = (0.01 * torch.randn(n_c, n_k, steps, 3, dtype=dtype)).requires_grad_(True)
    params = [z, g_free] if any(c.free for c in candidates) else [z]
    opt = torch.optim.Adam(params, lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, iterations, eta_min=lr * 0.02)

    def gains() -> torch.Tensor:
        return _structure(free_mask * g_free + (1.0 - free_mask) * fixed)

    history: list[float] = []
    for _ in range(iterations):
        opt.zero_grad()
        terms = cost_terms(gains(), torch.tanh(z), tasks_t, weights, scales)
        loss = cast(torch.Tensor, sum(terms.values())).sum()
        loss.backward()
        opt.step()
        sched.step()
        history.append(float(loss.detach()))
    window = max(10, iterations // 10)
    change = abs(history[-window] - history[-1]) / max(abs(history[-1]), 1e-12)

    with torch.no_grad():
        g = gains()
        a = torch.tanh(z)
        terms = cost_terms(g, a, tasks_t, weights, scales)
        states, _ = rollout(g, a, tasks_t['start'], tasks_t['duration'], scales)
        dist_o2 = dist_to_orthogonal(g[:, :2, :2])
        svals = torch.linalg.svdvals(g[:, :2, :2])
    results = []
    for i, cand in enumerate(candidates):
        t = {k: float(v[i]) for k, v in terms.items()}
        results.append(CandidateResult(
            name=cand.name, gain=g[i].numpy().copy(), terms=t, total=sum(t.values()),
            dist_o2=float(dist_o2[i]), singular_values=svals[i].numpy().copy(),
            trajectories=states[i].numpy().copy(), actions=a[i].numpy().copy()))
    return SolveResult(candidates=results, iterations=iterations, converged=change < tol,
                       final_relative_change=change, wall_time=time.perf_counter() - t0)


def straight_line_expectation(distance: float, duration: float, weights: Weights,
                              scales: Scales) -> float:
    """Distance travelled by the optimum with G = I on a straight task (no turn, no depth).

    J(d) = alpha (D - d)^2 + beta m_v d^2 / (v_half^2 T) + gamma d is quadratic in the
    travelled distance d (constant a is optimal), so dJ/dd = 0 gives it in closed form.
    """
    m_v = float(weights.m[1, 1])
    return ((2.0 * weights.alpha * distance - weights.gamma)
            / (2.0 * weights.alpha + 2.0 * weights.beta * m_v
               / (scales.forward ** 2 * duration)))


def physical_gain(gain3: np.ndarray, a_half: np.ndarray, u_half: np.ndarray) -> np.ndarray:
    """Embed the normalised motion block in the node's 5x5 G (physical units).

    G_phys = diag(u_half) G_norm diag(1 / a_half); tilt and gripper keep the intuitive
    diagonal.
    """
    g = np.eye(5)
    g[1:4, 1:4] = gain3
    return np.diag(u_half) @ g @ np.diag(1.0 / a_half)


@dataclass
class OptimalityCheck:
    """First-order test of the intuitive map G = I (envelope theorem).

    With the intuitive map's optimal a(t) held as a robot trajectory, perturbing G to
    I + eps E and re-solving a = G^-1 u changes the effort by -2 eps tr(E C), with
    C = beta sum a a' M dt, while dist grows by eps ||sym E||_F. Rotations (antisymmetric E)
    cost nothing in dist, so G = I is stationary only if antisym(C) = 0 (true for an
    isotropic M), and stretching does not pay only if delta >= 2 ||sym C_drive||_F and
    delta >= 2 C_zz. That threshold is the critical delta.
    """

    critical_delta: float
    rotation_gradient: float   # ||antisym(C_drive)||_F: 0 means rotations tie
    matrix: np.ndarray


def intuitive_optimality(intuitive: CandidateResult, tasks: list[Task],
                         weights: Weights) -> OptimalityCheck:
    a = intuitive.actions                                   # K x N x 3
    dt = np.array([t.duration for t in tasks]) / a.shape[1]
    c = weights.beta * np.einsum('kni,knj,k->ij', a, a, dt) @ weights.m
    drive = c[:2, :2]
    sym = (drive + drive.T) / 2.0
    anti = (drive - drive.T) / 2.0
    critical = max(2.0 * float(np.linalg.norm(sym)), 2.0 * float(c[2, 2]))
    return OptimalityCheck(critical_delta=critical,
                           rotation_gradient=2.0 * float(np.linalg.norm(anti)), matrix=c)
