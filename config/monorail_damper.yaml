# The monorail sled with elastomer vibration dampers (docs/model.md part B, the monorail paper's
# Table 1 plus the reconstructed k_t and I_yy), on a rail with the vertical irregularity of
# Holloman's tolerance, at a constant Mach 1 for 10 s. Only the parameters that differ from
# the defaults (config/holloman_1961.yaml) are listed.
sled_params:
  ros__parameters:
    vertical:
      mass_body: 14.69              # kg
      inertia_y: 1.154              # kg m^2 (reconstructed)
      mass_slipper: 0.79            # kg, each
      damper:
        stiffness: 370000.0         # N/m, each
        damping: 29.94              # N s/m, each
      contact:
        stiffness: 197600.0         # N/m, each (reconstructed)
      a1: 0.450                     # m
      a2: 0.393                     # m
      e1: 0.285                     # m
      e2: 0.195                     # m
    profile:
      u0: 340.0                     # m/s
      u_max: 340.0
      hold_s: 10.0
    rail:
      vertical_amplitude: 0.000127  # m RMS

sled_simulator:
  ros__parameters:
    model: vertical
    rate_hz: 1000.0
