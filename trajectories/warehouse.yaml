# A second application: a rectangular plant corridor (a substation and pump
# room) whose classes come from assets/ (transformer, electrical_cabinet,
# axial_fan) beside a built-in class drawn from an asset file. Units: metres,
# degrees, seconds; every key is documented in docs/config.md.
version: 1
seed: 11
variations: 1

camera:
  width: 640
  height: 480
  hfov_deg: 90
  max_depth_m: 60
  depth_scale: 1000

tunnel:
  centreline:
    - [0, 0, 0]
    - [30, 0, 0]
    - [45, 4, 0]
    - [60, 14, 0]
  profile:
    shape: rectangular
    width: 7.0
    height: 5.0
    segments: 4
  sample_spacing: 0.25

# the dataset lists the built-in classes it places (ids 3 and 6 as in every dataset), not all six
builtin_classes: [centrifugal_pump, ladder]

classes:
  - {name: transformer, color: [148, 103, 189], placement: floor}
  - {name: electrical_cabinet, color: [140, 86, 75], placement: wall}
  - {name: axial_fan, color: [23, 190, 207], placement: roof}

objects:
  - class: transformer
    count: 4
    placement: {wall_gap: [0.3, 0.8]}
  - class: electrical_cabinet
    count: 6
    placement: {height: [1.2, 1.8], wall_gap: [0.0, 0.02]}
  - class: axial_fan
    count: 4
    placement: {roof_gap: [0.1, 0.4]}
  - class: centrifugal_pump
    count: 3
    assets: {split_case_pump: 1}
  - class: ladder
    count: 2

clutter:
  - {kind: cables, count: 2, length: [20, 40]}
  - {kind: grate, count: 4}

trajectory:
  frames: 40
  fps: 1.5
  speed_mps: 1.2
  start_station: 2.0
  eye_height: 1.65

outputs:
  rgb: true
  labels: true
  depth: true
  coco: true
  panoptic: true
  meshes: true
