from testbed.nodeproc import main

from plant_sim.node import build

if __name__ == "__main__":
    raise SystemExit(main("plant", build))
