# grasp_feedback_node's parameters (docs/console.md, "Feeling the grasp"). A real Newton
# gripper has no jaw sensor: jaw_topic stays empty and the jaw is estimated from the
# command. With the simulator, its jaw stands in for one: jaw_topic:=sim_node/joint_states.
grasp_feedback:
  ros__parameters:
    jaw_topic: ''
    feedback_topic: joy/set_feedback
    feedback_type: array      # joy_linux_node: JoyFeedbackArray; single: the SDL joy_node
    rumble: true
    intensity: 1.0
    stroke_time: 2.0          # s, closed to fully open at full command
    dead_band: 0.05
    closed_end: 0.05
    stall_time: 0.3           # s
    stall_fraction: 0.25
    slip_motion: 0.05
    jaw_timeout: 1.0          # s
    rate: 20.0                # Hz
