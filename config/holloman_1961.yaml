# The reference sled of Brauns & Melkus (1961) in the configuration of the paper's Fig. 11,
# as reconstructed in docs/model.md (SI units; the paper's imperial values in the comments).
# A ROS 2 parameter file: `ros2 run sled_ros params --ros-args --params-file <this file>`,
# or `sled run --config <this file>`.
sled_params:
  ros__parameters:
    slipper:
      play_inner: 0.00079248        # 0.0026 ft
      play_outer: 0.00079248        # 0.0026 ft
      front:
        stiffness: 1459390.2887139106  # N/m per slipper (1e5 lb/ft, exactly); front beam 2e5 lb/ft
      rear:
        stiffness: 2918780.5774278212  # N/m per slipper (2e5 lb/ft, exactly); rear beam 4e5 lb/ft
    lateral:
      mass: 508.0                   # kg (34.81 slug: 8960 lb of thrust give 8 g)
      inertia_z: 1151.4             # kg m^2 (849.2 slug ft^2)
      l_front: 1.3271               # m (4.354 ft)
      l_rear: 1.3950                # m (4.577 ft)
      l_coupling: 1.8791            # m (6.165 ft)
      gauge: 2.1336                 # m (7 ft)
    aero:
      rho: 1.0728                   # kg/m^3 (0.0020816 slug/ft^3, Holloman's altitude)
      c_y_beta: 0.5
      c_n_beta: -0.075
      c_n_r: -0.0914                # the paper's U c = -0.64 ft
      drag_area: 0.3615             # m^2 (3.891 ft^2)
    vertical:                       # the monorail damper sled of docs/model.md part B
      mass_body: 14.69
      inertia_y: 1.154
      mass_slipper: 0.79
      damper:
        stiffness: 370000.0
        damping: 29.94
      contact:
        stiffness: 197600.0
      a1: 0.450
      a2: 0.393
      e1: 0.285
      e2: 0.195
    profile:                        # paper Fig. 6: 200 ft/s, +8 g to 1800 ft/s, 15 s, -8 g; 27.43 s
      u0: 60.96
      u_max: 548.64
      accel: 78.4532
      brake: 78.4532
      hold_s: 15.0
      file: ''
    initial:
      y: 0.0
      psi: 0.0
      z: 0.0
      theta: 0.0
    wind:
      force: 0.0
      x_cp: 0.0
      gust:
        amplitude: 0.0
        start: 0.0
        duration: 0.0
    rail:                           # Holloman's alignment tolerances, read as RMS amplitudes
      amplitude: 0.000127           # master (left) rail: 0.005 in
      right_ratio: 2.0              # other rail: 0.01 in
      vertical_amplitude: 0.000127
      seed: 1961
      psd_cutoff: 2.70505249343832  # rad/m: FRA Omega_c = 0.8245 rad/ft, exactly
      wavelength_min: 1.0
      wavelength_max: 100.0
      spacing: 0.25
      file: ''
    integration:
      step: 0.001
      rtol: 1.0e-05
      vertical_step: 0.0005
    limits:
      small_angle: 0.0174
      max_angle: 0.1
      max_displacement: 0.1
    instruments:                    # virtual accelerometers: /sled/imu/<station>
      stations: [nose, payload]
      nose: {x: 2.6, y: 0.0, z: 0.3}        # ahead of the front slipper beam [m, body axes]
      payload: {x: 0.4, y: 0.0, z: 0.25}    # the guidance package under test, near the c.g.
      noise_density: 0.0            # m/s^2/sqrt(Hz), one-sided, before the filter
      bias: 0.0                     # turn-on bias, standard deviation [m/s^2]
      bias_walk: 0.0                # bias random walk [m/s^2/sqrt(s)]
      bandwidth_hz: 0.0             # anti-alias corner; 0: none
      range: 0.0                    # full scale [m/s^2]; 0: no clipping
      seed: 0
      gyro_noise_density: 0.0       # rad/s/sqrt(Hz), one-sided (the gyros: gz-sensors' model)
      gyro_bias: 0.0                # turn-on bias, standard deviation [rad/s]
      gyro_bias_walk: 0.0           # bias random walk [rad/s/sqrt(s)]
    ensemble:                       # sled ensemble: each run perturbed in what is uncertain
      seed: 0
      offset: 1.0                   # initial.y uniform within +-1 x the play
      play_tolerance: 0.03          # each play: normal, 3 % standard deviation
      rails: 1                      # each run on rails of its own
    faults:                         # telemetry faults (docs/interface.md, /sled/faults): none
      seed: 0
      dropout: {rate: 0.0, mean_burst: 1.0, topics: ['/sled/imu/*']}   # fraction lost; mean burst [samples]
      dead: {station: '', start_s: 0.0, end_s: 0.0}         # a station: '' none, '*' every one
      stuck: {station: '', start_s: 0.0, end_s: 0.0}        # end_s 0: to the run's end
      saturation: {station: '', level: 0.0}                 # clipped at +-level [m/s^2]
      spikes: {station: '', rate: 0.0, size: 0.0}           # per second; size [m/s^2]
      noise_burst: {station: '', density: 0.0, start_s: 0.0, end_s: 0.0}   # [m/s^2/sqrt(Hz)]
      stamp_jump: {offset_s: 0.0, at_s: 0.0, topics: ['/sled/imu/*']}
      latency: {mean_s: 0.0, jitter_s: 0.0, topics: ['/sled/imu/*']}

sled_simulator:
  ros__parameters:
    model: both
    rate_hz: 1000.0
