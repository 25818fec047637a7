format: edge.recording/1
frame_encoding: jpeg
jpeg_quality: 72
width: 752
height: 480
rate_hz: 20.0
metadata:
  scene:
    generator: edge.synth/1
    name: easy_dromedary
    category: easy
    object: dromedary
    dynamic: true
    seed: 0
    preset: 752x480
    preset_note: EuRoC-like (MT9V034, fx about 458)
    frames: 120
    rate_hz: 20.0
    baseline_m: 0.12
    fx: 458.0
    noise_sigma: 1.5
    psf_sigma: 0.8
    still_fraction: 0.35
    moves_from_t_ns: 2100000000
    first_moving_frame: 43
    moving: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
    world_frame: 'left camera at the first frame (OpenCV axes: x right, y down, z forward)'
    mask: ground-truth mask marks the dynamic object's visible pixels on every frame
