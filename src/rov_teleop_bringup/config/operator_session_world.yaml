# The world the bundled operator session (bags/operator_session) was scripted in: a
# shallow harbour floor at 1.85 m, one sample lying where the operator closes the hand
# (about 41 s into the session) and a drop zone where they open it again (about 56 s).
# The chain runner loads it after sim.yaml when it plays that session.
sim_node:
  ros__parameters:
    sea_floor_depth: 1.85
    object_ids: ['sample']
    object_x: [3.34]
    object_y: [1.06]
    object_depth: [-1.0]
    object_size: [0.05]
    drop_zone_x: 4.75
    drop_zone_y: 2.8
    drop_zone_radius: 0.75
