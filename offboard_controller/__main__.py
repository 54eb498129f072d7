from testbed.nodeproc import main

from offboard_controller.node import build

if __name__ == "__main__":
    raise SystemExit(main("offboard_controller", build))
