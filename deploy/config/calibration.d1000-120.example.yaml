# EXAMPLE ONLY: the layout of a MYNT EYE D1000-120 calibration for edge-slam (edge.calibration/1,
# see recordings/README.md), at 2560x720 side by side = 1280x720 per eye, NOT rectified.
#
# These numbers come from the datasheet (f = 2.45 mm, 3.75 um pixels -> fx ~ 653 px; 120 mm
# baseline), not from a camera: distortion is left at zero, which the -120's wide lens is not.
# Replace every value with your unit's calibration before use (deploy/README.md, "Calibration").
# edge-slam refuses the MYNT EYE SDK's made-up defaults (fx = 979.8, what the SDK returns when it
# could not read the device), so a failed export cannot slip through as a calibration.
format: edge.calibration/1
rectified: false
left:
  width: 1280
  height: 720
  fx: 653.3
  fy: 653.3
  cx: 640.0
  cy: 360.0
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]   # k1 k2 p1 p2 k3 (OpenCV radial-tangential)
right:
  width: 1280
  height: 720
  fx: 653.3
  fy: 653.3
  cx: 640.0
  cy: 360.0
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
# left-camera point -> right-camera frame: the right camera sits 0.12 m to the left's right
T_right_left:
  - [1.0, 0.0, 0.0, -0.12]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
