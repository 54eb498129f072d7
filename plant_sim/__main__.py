from plant_sim.node import build
from testbed.nodeproc import main

if __name__ == "__main__":
    raise SystemExit(main("plant", build))
