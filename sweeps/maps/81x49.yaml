# 0.025 m spacing over 2.0 m x 1.2 m.
rows: 81
cols: 49
