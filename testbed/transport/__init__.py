"""Transports: the Zenoh driver (one process per node) lives in ``zenoh.py``."""
