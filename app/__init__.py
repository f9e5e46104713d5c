"""ctrnn-lab app: the command line, the web lab (FastAPI + viser), the worker, the figures."""
