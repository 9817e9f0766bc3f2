"""
Synthetic road input: ISO 8608 road profiles, a half-car floor, an IMU model, whole recordings;
on a 3-D road (road3d, fullcar, synth3d) two wheel tracks, roll, corners, bumps, potholes.

Used by ``python -m npts_ros synth`` and by the tests as independent truth.
"""
