# video_node's parameters, at their defaults (docs/video.md explains each).
# ros2 run rov_video video_node --ros-args --params-file <this file>
video_node:
  ros__parameters:
    port: 5600
    address: 0.0.0.0
    calibration_file: ''
    frame_id: camera_optical_frame
    publish_raw: true
    jpeg_quality: 80
    jpeg_max_fps: 30.0
    use_capture_time: true
    capture_time_extension_id: 1
    stale_warn: 1.0
    stale_error: 3.0
    diagnostics_period: 1.0
