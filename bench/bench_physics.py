"""Physics steps per second and real-time factor (issue 4), against bare pymunk.

Ours: the plant node's tick (drive model, friction limit surface, plate and
odometry sensing, truth messages at their rates) for 1 box + N robots.
Baseline, in the same run: ``space.step`` alone on an identical space (same
bodies, shapes and joints), i.e. bare pymunk without our node.
"""

from __future__ import annotations

import time

from plant_sim.node import PlantNode
from testbed.scenario import for_trial, load_scenario


def placements(n: int) -> list[tuple[float, float, float]]:
    if n == 2:
        return [(-0.9, 0.5, 0.0), (-0.9, -0.5, 0.0)]
    return [(-0.9 - 0.8 * (i // 4), -1.5 + 1.0 * (i % 4), 0.0) for i in range(n)]


def node_for(n: int) -> PlantNode:
    sc, _ = for_trial(load_scenario("deploy/scenarios/paper.toml", ["plant.walls=[]"]), 0)
    node = PlantNode(sc, (0.0, 0.0, 0.0), placements(n))
    for rs in node.world.robots:
        node.world.set_wheels(rs.robot_id, 0.2, 0.2)
    return node


def ours(n: int, steps: int) -> float:
    node = node_for(n)
    t0 = time.perf_counter()
    for k in range(steps):
        node.on_timer("step", k * 4_166_667)
    return steps / (time.perf_counter() - t0)


def world_only(n: int, steps: int) -> float:
    """The plant's physics with its drive model and friction law, no sensing or messages."""
    world = node_for(n).world
    t0 = time.perf_counter()
    for _ in range(steps):
        world.step()
    return steps / (time.perf_counter() - t0)


def bare(n: int, steps: int) -> float:
    space = node_for(n).world.space
    dt = 1.0 / 240.0
    t0 = time.perf_counter()
    for _ in range(steps):
        space.step(dt)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    for n, steps in ((2, 20000), (20, 5000)):
        b = bare(n, steps)
        w = world_only(n, steps)
        a = ours(n, steps)
        print(f"1 box + {n:2d} robots: ours {a:8.0f} steps/s (real-time factor {a / 240:6.1f} at "
              f"240 Hz), bare pymunk {b:8.0f} steps/s, ratio {a / b:.2f} (goal >= 0.8)")
        print(f"    per step: bare {1e6 / b:5.1f} us, + drive model and friction "
              f"{1e6 / w - 1e6 / b:5.1f} us, + sensing and messages {1e6 / a - 1e6 / w:5.1f} us")


if __name__ == "__main__":
    main()
