"""
The NPTS pitch-plane model: parameters, Eq. 31 state space, modes, discretisation.

Pure numpy/scipy: no ROS, no I/O beyond reading a parameters file.
"""
