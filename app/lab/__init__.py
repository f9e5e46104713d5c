"""The lab's state and its parts: ``Lab`` (the state), pacing, frames, maps and JSON views."""

from app.lab.frames import Frame, FrameBuilder, Sensing
from app.lab.lab import Controls, Lab, Levels, Run
from app.lab.maps import MapCache
from app.lab.pacing import Pacer, check_speed

__all__ = ["Controls", "Frame", "FrameBuilder", "Lab", "Levels", "MapCache", "Pacer", "Run",
           "Sensing", "check_speed"]
