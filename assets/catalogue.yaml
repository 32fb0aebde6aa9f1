# mine_o3d's bundled assets: every file here is made by assets/make_assets.py.
# Keys are documented in docs/assets.md; paths are relative to this folder.
version: 1
assets:
  - name: centrifugal_pump_mm
    file: centrifugal_pump_mm.obj     # the parametric pump, exported in millimetres, Z up
    class: centrifugal_pump
    units: mm
    up: +z
    front: -y
    anchor: floor
    placement: floor
    scale: [0.85, 1.2]
  - name: split_case_pump
    file: split_case_pump.obj         # millimetres, Y up, front along +z
    class: centrifugal_pump
    units: mm
    up: +y
    front: +z
    anchor: floor
    placement: floor
    size: [1.6, 2.2]
  - name: butterfly_valve
    file: butterfly_valve.ply         # metres; the file's origin is on the pipe axis, the pipe along +x
    class: valve
    up: +z
    front: +x
    anchor: pipe_axis
    placement: on_pipe
    scale: [0.8, 1.1]
  - name: axial_fan
    file: axial_fan.stl               # inches; an open duct ring (not watertight)
    class: axial_fan
    units: inch
    up: +z
    front: -y
    anchor: roof
    placement: roof
    size: [1.0, 1.5]
  - name: junction_box
    file: junction_box.off            # wall-mounted; its back plate is on +y
    class: electrical_cabinet
    up: +z
    front: -y
    anchor: wall
    placement: wall
    scale: [0.9, 1.3]
  - name: transformer
    file: transformer.gltf            # glTF with its PNG albedo (transformer_albedo.png)
    class: transformer
    up: +z
    front: -y
    anchor: floor
    placement: floor
    size: [1.5, 2.1]
    roughness: 0.6
    metallic: 0.2
