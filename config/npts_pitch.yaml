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
      # The 3-D model kinds (roll, 3d, 7dof; docs/model3d.md; `modes --kind`). No published
      # values exist: every one below is an ASSUMPTION until a fit or a measurement replaces it.
      Ix: 12.0                # kg m^2, roll inertia about the CoM (ASSUMPTION: box estimate, 8-16)
      Iz: 72.8                # kg m^2, yaw inertia about the CoM, 7dof (ASSUMPTION: = Iy)
      b_foot: 0.25            # m, half-track of the foot wheels (ASSUMPTION: base ~0.5 m wide)
      b_head: 0.25            # m, half-track of the head wheels (ASSUMPTION: base ~0.5 m wide)
      y_patient: 0.0          # m, neonate left of the CoM (ASSUMPTION: on the centreline)
      foot_left_share: 0.5    # share of K1, C1 on the left foot wheel (ASSUMPTION: even)
      head_left_share: 0.5    # share of K2, C2 on the left head wheel (ASSUMPTION: even)
      kx_wheel: 50000.0       # N/m per wheel, longitudinal, 7dof (ASSUMPTION: identify from data)
      ky_wheel: 50000.0       # N/m per wheel, lateral, 7dof (ASSUMPTION: identify from data)
      cx_wheel: 500.0         # N s/m per wheel, longitudinal, 7dof (ASSUMPTION: identify)
      cy_wheel: 500.0         # N s/m per wheel, lateral, 7dof (ASSUMPTION: identify)
      surge_moment: dalembert   # dalembert ((M r + m h) x'', rigid body) | paper (Iy x''/r, 1.70x)
    # Node settings of `estimator` (these are the defaults; `python -m npts_ros estimator
    # --help` lists every parameter with its unit and range).
    input:
      stamp_source: auto        # header | receive | auto (reception time where a stamp is 0)
      expected_frame_id: ''     # IMU frame_id to expect ('' checks nothing)
      batch_period_s: 0.001     # s, let more messages arrive this long before processing (0: at once)
      hold: foh                 # foh | zoh | compensated (inverse-sinc^2 equaliser, 3 samples later)
    mounting:                   # sensor frame in the vehicle frame (REP 103, URDF rpy), rad
      roll_rad: 0.0
      pitch_rad: 0.0
      yaw_rad: 0.0
    output:
      frame_id: base_link       # frame_id of npts/accel and neonate/accel
    psd:
      rate_hz: 1.0              # Hz, publishing rate of the psd topic
      nperseg: 1000             # samples per segment (paper: 1000)
      noverlap: -1              # samples, -1: nperseg // 2 (paper: 50 %)
      segments: 8               # segments averaged
      window: hann
      detrend: constant         # constant | linear | none
    metrics:
      tau_s: 1.0                # s, ISO 2631-1 running r.m.s. (MTVV)
      exposure_s: 0.0           # s, daily exposure for the Annex B caution zones (0: as recorded)
    validation:                 # NPTS / neonate IMUs against the model, either estimation.mode
      neonate_topic: neonate/imu   # '' for none (the NPTS IMU is estimation.npts_topic)
      bands_hz: 2-6, 6-10, 10-16   # Hz
      db_threshold: 3.0         # dB, a judged band further off mismatches
      coherence_min: 0.5        # bands with less coherence are not judged
      warn_after_s: 60.0        # s of mismatch, then WARN "model does not fit this vehicle"
    diagnostics:
      period_s: 1.0             # s
    # QoS overrides (read at start-up), e.g. for a bridge that publishes reliable:
    # qos_overrides:
    #   /floor/imu:
    #     subscription:
    #       reliability: reliable
    #       depth: 1000
