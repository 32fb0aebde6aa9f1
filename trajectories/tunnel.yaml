# mine_o3d default walk: a ~100 m arched haulage drive with a bend to the left
# and a ramp, and unlabelled clutter. Its datasets have seven equipment classes:
# the six built-in ones (pumps and valves partly from asset files) and a seventh,
# transformer (category id 10), added under classes: from a mesh file in assets/.
# Units: metres, degrees, seconds.
# Every key is documented in docs/config.md; unknown keys are errors.
version: 1
seed: 7
variations: 1

camera:
  width: 640
  height: 480
  hfov_deg: 90
  grid: null            # [columns, rows] of the ray grid; null = image size
  max_depth_m: 60
  depth_scale: 1000     # depth PNG units per metre (1000 = mm, up to 65.5 m)
  sensor:               # the RGB camera (mine_o3d/sensors/camera.py); every effect is off at 0 / null
    exposure_s: 0.01    # motion blur over 10 ms of the walk
    ev: -0.5            # stops
    white_balance: [1.0, 1.0, 1.05]
    vignetting: 0.3     # share of the cos⁴ fall-off
    full_well_e: 6000   # electrons at full scale: shot noise
    read_noise_e: 6     # electrons rms
    gamma: 1.8          # pixel = light^(1/1.8)
  haze: {density_per_m: 0.03, airlight: 0.05}   # dust: e^(−0.03·r), lit by the cap lamp

tunnel:
  centreline:           # floor centre line through these control points
    - [0, 0, 0]
    - [25, 0, 0]
    - [50, 6, 0.8]
    - [72, 19, 2.2]
    - [98, 27, 2.6]
  profile:
    shape: arched       # arched | rectangular
    width: 5.0
    height: 4.5
    wall_height: 3.0    # springline of the arch
  sample_spacing: 0.25
  rock:                 # rock with shape (docs/config.md: tunnel.rock); all 0 = the smooth design profile
    amplitude_m: 0.3    # bare-rock roughness on walls and roof, ± metres
    overbreak_m: 0.10   # walls and roof move outward only, by 0 to overbreak + amplitude
    scale_m: 1.5
    octaves: 2
    spacing_m: 0.25     # vertex spacing of the displaced surface (≈ 600 triangles per metre here)
    floor: {amplitude_m: 0.02, rut_depth_m: 0.04, loose_rock_m: 0.05, loose_rock_density: 0.3}
    shotcrete: {share: 0.4, section_m: [10, 30], smoothing: 0.25}

classes:                # classes of this trajectory, beside the six built-in ones (assets/catalogue.yaml)
  - {name: transformer, color: [148, 103, 189], placement: floor}

objects:
  - class: pipe
    count: 4
    placement: {side: either, height: [1.9, 2.7], pass_through: 0.5}
    size: {diameter: [0.12, 0.3], length: [25, 45]}
  - class: valve
    count: 6
    assets: {parametric: 3, butterfly_valve: 1}     # weights: the parametric gate valve or an asset file
  - class: ladder
    count: 4
  - class: induction_motor
    count: 4
  - class: heat_exchanger
    count: 2
  - class: centrifugal_pump
    count: 4
    assets: {parametric: 2, split_case_pump: 1, centrifugal_pump_mm: 1}
  - class: transformer
    count: 2

clutter:                # unlabelled look-alikes: in the label maps as 'clutter', never COCO instances
  - {kind: rails, count: 1, length: [70, 95]}
  - {kind: cables, count: 2, length: [30, 60]}
  - {kind: duct, count: 1, length: [60, 95]}
  - {kind: rock_bolts, count: 6}
  - {kind: grate, count: 3}

trajectory:
  frames: 100
  fps: 1.5
  speed_mps: 1.2
  start_station: 2.0
  eye_height: 1.65
  lateral_offset: 0.0
  step: {frequency_hz: 1.8, bob_vertical_m: 0.02, bob_lateral_m: 0.015}
  head: {yaw_deg: 4, pitch_deg: 2.5, roll_deg: 1.0, natural_frequency_hz: 0.4, damping: 0.8}

randomise:              # per variation (per object for paint, per frame for cap lamp and exposure); defaults change nothing
  paint_hue_deg: 12
  paint_saturation: [0.75, 1.15]
  paint_value: [0.75, 1.15]
  rust: [0.0, 0.3]
  dirt: [0.0, 0.4]
  wetness: [0.0, 0.6]
  rock_hue_deg: 8
  rock_value: [0.8, 1.2]
  floor_value: [0.8, 1.2]
  lamp_height_m: [-0.3, 0.3]
  cap_lamp_kelvin: [4500, 6500]
  cap_lamp_flicker: [0.85, 1.0]
  exposure_ev: [-0.3, 0.3]      # stops, per frame, on top of camera.sensor.ev

outputs:
  rgb: true             # RGB frames, shaded from the rays (render.engine); false: labels only
  labels: true
  depth: true
  normals: false
  coco: true
  panoptic: true
  polygons: false       # true: polygons for hole-free masks, RLE for the rest
  meshes: true
  min_area_px: 4
  jpeg_quality: 90      # RGB frames as .jpg; 0 = PNG
