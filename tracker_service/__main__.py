from testbed.nodeproc import main
from tracker_service.node import build

if __name__ == "__main__":
    raise SystemExit(main("tracker_service", build))
