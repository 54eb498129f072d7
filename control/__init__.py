"""Pure control math of Neumann & Kitts (TMech 2016): numpy only, no I/O.

Equation map (paper -> function):

=====  ==========================================================
(1)    :func:`control.path.heading_torque`
(2)    :func:`control.path.desired_heading`
(3)    :func:`control.path.actuation_vector`
(4)    robot pose vector r: :class:`control.cluster.TwoRobotCluster` docs
(5)    cluster pose vector c: same
(6)    :meth:`control.cluster.TwoRobotCluster.forward`
(7)    :meth:`control.cluster.TwoRobotCluster.inverse`
(8)    :meth:`control.cluster.TwoRobotCluster.jacobian`
(9)    :func:`control.cluster.cluster_velocity`
(10)   :func:`control.cluster.robot_velocity` (via ``jacobian_inverse``)
(11)   robot force vector f: :func:`control.cluster.robot_forces_from_plates`
(12)   cluster force vector tau: :func:`control.cluster.cluster_force`
(13)   :func:`control.cluster.robot_force`
(14)   :func:`control.cluster.cluster_force`
(15)   :func:`control.hybrid.desired_cluster_force`
(16)   :func:`control.hybrid.force_law`
(17)   :func:`control.hybrid.position_law`
(18)   :func:`control.hybrid.selection_matrices`
=====  ==========================================================
"""
