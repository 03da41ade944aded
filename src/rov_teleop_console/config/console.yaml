# The operator console's parameters (docs/console.md). Loopback only by default: any
# other bind_address needs an access token (given here, in ROV_CONSOLE_TOKEN, or
# generated at start and printed in the URL).
console:
  ros__parameters:
    bind_address: 127.0.0.1
    port: 8080
    token: ''
    rov_image_topic: camera/image_raw/compressed   # the ROV camera: the main view
    image_topic: image_raw/compressed   # the camera the landmark node reads (picture in picture)
    image_transport: compressed
    annotate: true                      # draw hand/landmarks and head/pose on it
    mirror: true                        # as the landmark node's mirror parameter
    max_fps: 15.0                       # the operator camera
    rov_max_fps: 30.0                   # the ROV camera
    jpeg_quality: 75
    telemetry_rate: 25.0
    max_clients: 8
    send_timeout: 2.0
    bridge_name: mavlink_bridge
    mapping_name: mapping_node
    sim_name: sim_node
    grasp_name: grasp_feedback
