# mine_o3d mapping walk: a ~40 m arched drive in bare rock with a bend, walked at 20 fps so
# that frame-to-frame RGB-D odometry can track it (0.06 m between frames).
# `python -m mine_o3d.map` fuses it; tests and docs/mapping figures use it.
# Units: metres, degrees, seconds. Every key is documented in docs/config.md.
version: 1
seed: 11
variations: 1

camera:
  width: 640
  height: 480
  hfov_deg: 90
  max_depth_m: 20
  depth_scale: 1000     # depth PNG units per metre (1000 = mm)
  depth_sensor:         # depth/ holds what this sensor reports; depth_gt/ the raycast depth
    model: structured_light   # disparity noise and 1/8-px steps (error ∝ z²), grazing, edge and dark losses
    max_range_m: 10

tunnel:
  centreline:
    - [0, 0, 0]
    - [15, 0, 0]
    - [30, 4, 0.4]
    - [42, 10, 0.8]
  profile: {shape: arched, width: 5.0, height: 4.5, wall_height: 3.0}
  sample_spacing: 0.25
  rock:                 # bare rock: without it the drive is a smooth tube, degenerate along its axis for LiDAR
    amplitude_m: 0.3    # odometry (docs/mapping.md, "LiDAR odometry")
    overbreak_m: 0.10
    scale_m: 1.5
    octaves: 2
    spacing_m: 0.25
    floor: {amplitude_m: 0.02, rut_depth_m: 0.04, loose_rock_m: 0.05, loose_rock_density: 0.3}

objects:
  - class: pipe
    count: 2
    placement: {side: either, height: [1.9, 2.7]}
    size: {length: [12, 25]}
  - class: valve
    count: 3
  - class: ladder
    count: 2
  - class: induction_motor
    count: 2
  - class: heat_exchanger
    count: 1
  - class: centrifugal_pump
    count: 2

trajectory:
  frames: 600           # 30 s of walking: 36 m
  fps: 20
  speed_mps: 1.2
  start_station: 1.0
  eye_height: 1.65
  head: {yaw_deg: 4, pitch_deg: 2.5, roll_deg: 1.0, natural_frequency_hz: 0.4, damping: 0.8}

lidar:                  # a 32-channel spinning LiDAR on the helmet, sweeping at 10 Hz (timed points);
  preset: 32            # python -m mine_o3d.map --source lidar maps it, KISS-ICP tracks it (docs/mapping.md)

imu:                    # accelerometer and gyroscope at 200 Hz in the camera frame (scenes/<s>/imu.csv, imu.yaml)
  rate_hz: 200          # Kalibr's example noise (ADIS16448) by default: docs/config.md

outputs:
  rgb: true             # odometry's photometric term uses it
  labels: true          # class votes of the semantic map
  depth: true
  coco: false
  panoptic: false
  meshes: true
