"""
Synthetic road input: ISO 8608 road profiles, a half-car floor, an IMU model, whole recordings.

Used by ``python -m npts_ros synth`` and by the tests as independent truth.
"""
