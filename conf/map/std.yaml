# Robot-centred, yaw-aligned elevation map: rows along base x (forward), cols along base y (left).
# 26 x 16 cells over 2.0 m x 1.2 m -> 0.08 m spacing. Channels: base-frame (x, y, z) [m].
tag: ${.rows}x${.cols}   # e.g. "26x16"; used in run names and tables
rows: 26        # H, along x
cols: 16        # W, along y
length_x: 2.0   # [m] extent along x, centred on the base: x in [-1.0, 1.0]
length_y: 1.2   # [m] extent along y, centred on the base: y in [-0.6, 0.6]
channels: 3
