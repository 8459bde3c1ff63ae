# The onboard RGB camera of the predator detector: mvBlueFOX-MLC200wC (752x480) with a
# 3.5 mm lens, about 70 x 48 degrees. ROS camera_info format (plumb_bob, no distortion:
# the synthetic frames are rendered through an ideal pinhole).
camera_name: rgb_front
image_width: 752
image_height: 480
distortion_model: plumb_bob
camera_matrix:
  rows: 3
  cols: 3
  data: [540.0, 0.0, 375.5, 0.0, 540.0, 239.5, 0.0, 0.0, 1.0]
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
