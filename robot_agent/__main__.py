from testbed.nodeproc import main

from robot_agent.node import build

if __name__ == "__main__":
    raise SystemExit(main("robot_agent", build))
