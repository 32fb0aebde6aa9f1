"""What a camera or scanner on the head records, one file each: raycast
labels (raycast), the RGB render (render), the lens (lens), the camera model
(camera, blur), depth-sensor noise (depth) and the LiDAR (lidar)."""
