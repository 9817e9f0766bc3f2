"""
The NPTS model: parameters, Eq. 31 state space, the 3-D kinds, modes, discretisation.

Pure numpy/scipy: no ROS, no I/O beyond reading a parameters file.
"""
