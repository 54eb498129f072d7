from robot_agent.node import build
from testbed.nodeproc import main

if __name__ == "__main__":
    raise SystemExit(main("robot_agent", build))
