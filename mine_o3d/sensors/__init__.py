"""What a camera or scanner on the head records, one file each: raycast
labels (raycast), the RGB shaded from the rays (raytrace, shading, textures) or
drawn by Filament (render), the lens (lens), the camera model
(camera, blur), depth-sensor noise (depth) and the LiDAR (lidar)."""
