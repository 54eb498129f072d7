from offboard_controller.node import build
from testbed.nodeproc import main

if __name__ == "__main__":
    raise SystemExit(main("offboard_controller", build))
