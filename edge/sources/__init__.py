"""Sensor sources: publishers of frames, calibration and robot telemetry on zenoh.

Each module reads one kind of input (an NTU ``.skeleton`` + ``_rgb.avi`` pair, a Kinect CSV,
an Azure Kinect device, a synthetic cell) and hands wire messages (``shared.wire``) to the
shared publishing loop in ``edge.sources.publish``. Heavy or optional dependencies (cv2,
zenoh, pyk4a) are imported by the modules that need them, not here.
"""
