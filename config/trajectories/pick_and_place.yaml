# Pick and place (uam_core/trajectory.py, PickAndPlace), read after config/mission.yaml:
# uam batch|run --trajectory pick_and_place. Hold the start pose hold_time, then each
# waypoint in turn: a minimum-jerk move of move_time (rest to rest) and a hold of hold_time.
# Waypoints: offsets from the start pose, four numbers each: dx dy dz [m] dyaw [rad].
/**:
  ros__parameters:
    trajectory: pick_and_place
    pick_and_place:
      waypoints: [0.4, 0.0, -0.2, 0.3,      # reach out and down: pick
                  0.4, 0.4, 0.1, 0.0,       # carry up and across
                  -0.2, 0.4, -0.2, -0.3,    # down: place
                  0.0, 0.0, 0.0, 0.0]       # back to the start
      move_time: 3.0                    # s per move
      hold_time: 2.0                    # s at the start and at each waypoint
