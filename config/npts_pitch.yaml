# NPTS pitch-plane model parameters: the paper's Tables I and III, SI units, paper symbols.
# A ROS 2 parameters file: `ros2 run npts_ros estimator --ros-args --params-file THIS`;
# the offline tools read the same file with --params THIS.
estimator:
  ros__parameters:
    model:
      K1: 420000.0   # N/m, foot interface stiffness (Table III)
      K2: 240000.0   # N/m, head interface stiffness (Table III)
      k: 8000.0      # N/m, mattress stiffness (Table III)
      C1: 1700.0     # N s/m, foot interface damping (Table III)
      C2: 1700.0     # N s/m, head interface damping (Table III)
      c: 60.0        # N s/m, mattress damping (Table III)
      M: 227.5       # kg, NPTS and stretcher (Table I)
      m: 2.5         # kg, neonate (Table I)
      Iy: 72.8       # kg m^2, pitch inertia about the NPTS CoM (Table I)
      h: 0.6         # m, neonate height above datum (Table I)
      r: 0.43        # m, NPTS CoM height above datum (Table I)
      d1: 0.99       # m, CoM to foot of stretcher (Table I)
      d2: 1.04       # m, CoM to head of stretcher (Table I)
      f: 0.335       # m, forward offset of the neonate from the CoM (Table I)
