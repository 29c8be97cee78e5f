# 41 x 25 cells over 2.0 m x 1.2 m -> 0.05 m spacing. Same layout as map/std.
tag: ${.rows}x${.cols}
rows: 41
cols: 25
length_x: 2.0
length_y: 1.2
channels: 3
