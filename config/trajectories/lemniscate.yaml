# A figure eight with varying yaw (uam_core/trajectory.py, Lemniscate), read after
# config/mission.yaml: uam batch|run --trajectory lemniscate.
#   x = x0 + A sin s, y = y0 + B sin 2s, z = z0 + a_z (1 - cos s), psi = psi0 + a_psi sin s
# with s = w g(t) the helix's phase (quintic ramp of the speed from rest over ramp_time).
/**:
  ros__parameters:
    trajectory: lemniscate
    lemniscate:
      length: 0.6                       # m, A: half extent along world x
      width: 0.3                        # m, B: half extent along world y
      period: 12.0                      # s per figure eight once ramped up
      ramp_time: 3.0                    # s
      yaw_amplitude: 0.3                # rad, a_psi
      height_amplitude: 0.1             # m, a_z
