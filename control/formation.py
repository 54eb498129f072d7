"""An N-robot formation's push geometry, and the paper's gains spread over 3 N dimensions.

The paper's Fig. 2 pushes with two robots on the box's rear face, so its frame {O}
has +x along the push and every plate pushes along +x. For N robots on any faces
(the set points of :mod:`control.setpoints`) the laws run unchanged in a *push frame*
{P}: {O} turned by the push direction ``direction_rad`` (its x axis is the way the
path asks the object to go), with each plate pushing along its own face's inward
normal ``normals_rad[i]`` (in {P}), and the cluster set point ``c_d`` of
:class:`control.cluster_n.NRobotCluster` over the planned poses in {P}. For the paper's
push everything is zero and {P} = {O}, and :func:`control.architecture.architecture_tick`
computes exactly the numbers it did before (no rotation is applied when the angle is 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from control.cluster_n import NRobotCluster
from control.geometry import Array, wrap_angle
from control.hybrid import HybridParams


@dataclass(frozen=True, slots=True)
class Formation:
    """``direction_rad``: the push direction in {O}; ``normals_rad``: each robot's plate
    push direction in {P} (robot order of the cluster); ``c_d``: the cluster set point in
    {P} (3 N; None: the parameters' own ``c_d``, the paper's six); ``pair``: the robots
    (a, b) whose spacing is d (:class:`control.cluster_n.NRobotCluster`)."""

    normals_rad: tuple[float, ...] = (0.0, 0.0)
    direction_rad: float = 0.0
    c_d: tuple[float, ...] | None = None
    pair: tuple[int, int] = (0, 1)

    @property
    def n_robots(self) -> int:
        return len(self.normals_rad)

    @property
    def square(self) -> bool:
        """Every plate pushes along the push direction (the paper's single rear face)."""
        return all(n == 0.0 for n in self.normals_rad)

    def cluster(self) -> NRobotCluster:
        return NRobotCluster(self.n_robots, self.pair)


def push_frame(box_world: tuple[float, float, float],
               direction_rad: float) -> tuple[float, float, float]:
    """{P}'s pose in the world: the object's position, its heading plus the push direction.

    >>> push_frame((1.0, 2.0, 0.5), 0.0), push_frame((1.0, 2.0, 3.0), 1.0)[2]
    ((1.0, 2.0, 0.5), -2.2831853071795862)
    """
    if direction_rad == 0.0:
        return box_world
    return box_world[0], box_world[1], wrap_angle(box_world[2] + direction_rad)


def formation_from_poses(poses_p: Array, normals_rad: tuple[float, ...],
                         direction_rad: float) -> Formation:
    """The formation whose set point is the robots' poses ``poses_p`` in {P} (3 N).

    The pair is the two robots farthest apart across the push (largest and smallest y
    in {P}, the one with the larger y first, as the paper's robot 1 on the left), so
    theta_c is the formation's turn about the push and d its half-width.

    >>> f = formation_from_poses(np.array([-0.6, 0.0, 0, -0.6, 0.55, 0, -0.6, -0.55, 0]),
    ...                          (0.0, 0.0, 0.0), 0.0)
    >>> f.pair, [round(v, 3) for v in f.c_d]
    ((1, 2), [-0.6, 0.0, 0.0, 0.55, 0.0, 0.0, 0.0, 0.0, 0.0])
    """
    ys = [float(poses_p[3 * i + 1]) for i in range(len(normals_rad))]
    a, b = int(np.argmax(ys)), int(np.argmin(ys))
    if a == b or ys[a] - ys[b] < 0.1:  # d < 5 cm: theta_c is ill-defined, the law holds for good
        raise ValueError("formation: the robots must stand at least 0.1 m apart across the "
                         f"push, got a spread of {ys[a] - ys[b]:.3g} m")
    c_d = NRobotCluster(len(normals_rad), (a, b)).forward(np.asarray(poses_p, dtype=float))
    return Formation(tuple(float(n) for n in normals_rad), float(direction_rad),
                     tuple(float(v) for v in c_d), (a, b))


def to_push_frame(x_m: float, y_m: float, heading_rad: float,
                  direction_rad: float) -> tuple[float, float, float]:
    """A pose in {O} expressed in {P} (turned by ``direction_rad``).

    >>> [round(v, 6) for v in to_push_frame(1.0, 0.0, 0.0, math.pi / 2)]
    [0.0, -1.0, -1.570796]
    """
    c, s = math.cos(direction_rad), math.sin(direction_rad)
    return c * x_m + s * y_m, -s * x_m + c * y_m, wrap_angle(heading_rad - direction_rad)


def spread_gains(p: HybridParams, n_robots: int) -> HybridParams:
    """The paper's six gains per vector (x_c, y_c, theta_c, d, phi_1, phi_2) over an
    N-robot cluster's 3 N dimensions (x_c, y_c, theta_c, d, (u_k, v_k) for the N - 2
    others, phi_1..phi_N): each robot's shape coordinates take d's entry, the first
    robot's phi phi_1's, the others' phi_2's. Vectors already 3 N long are kept.

    >>> g = spread_gains(HybridParams(kp_pos=(0.0, 0.3, 0.0, 0.4, 0.5, 0.6)), 3)
    >>> g.kp_pos
    (0.0, 0.3, 0.0, 0.4, 0.4, 0.4, 0.5, 0.6, 0.6)
    """
    dof = 3 * n_robots
    if len(p.selection) == dof:
        return p

    def spread(v: tuple[float, ...]) -> tuple[float, ...]:
        return (*v[:4], *(v[3],) * (2 * (n_robots - 2)), v[4], *(v[5],) * (n_robots - 1))

    return replace(p, kp_force=spread(p.kp_force), kff=spread(p.kff), kp_pos=spread(p.kp_pos),
                   ki_pos=spread(p.ki_pos), selection=spread(p.selection),
                   pos_rate_max=spread(p.pos_rate_max))
