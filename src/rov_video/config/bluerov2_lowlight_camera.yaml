# A nominal calibration for the simulator's camera and a first guess for a BlueROV2's
# Low-Light HD USB camera in water: an ideal pinhole with 80 deg horizontal field of view
# at 640x480 (Blue Robotics' in-water figures, as rov_sim's camera uses), square pixels,
# no distortion. Calibrate a real camera (camera_calibration's cameracalibrator writes
# this format) and point video_node's calibration_file at the result. A stream of another
# size gets this scaled (docs/video.md), and says so in /diagnostics.
image_width: 640
image_height: 480
camera_name: bluerov2_lowlight
camera_matrix:
  rows: 3
  cols: 3
  data: [381.3611496301472, 0.0, 319.5, 0.0, 381.3611496301472, 239.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [381.3611496301472, 0.0, 319.5, 0.0, 0.0, 381.3611496301472, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
