# The helix (uam_core/trajectory.py, Helix): its parameters are in config/mission.yaml, the
# default trajectory; this file selects it by name (uam batch|run --trajectory helix).
/**:
  ros__parameters:
    trajectory: helix
