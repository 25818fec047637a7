format: edge.calibration/1
rectified: true
left:
  width: 752
  height: 480
  fx: 458.0
  fy: 458.0
  cx: 375.5
  cy: 239.5
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
right:
  width: 752
  height: 480
  fx: 458.0
  fy: 458.0
  cx: 375.5
  cy: 239.5
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
T_right_left:
- [1.0, 0.0, 0.0, -0.12]
- [0.0, 1.0, 0.0, 0.0]
- [0.0, 0.0, 1.0, 0.0]
- [0.0, 0.0, 0.0, 1.0]
