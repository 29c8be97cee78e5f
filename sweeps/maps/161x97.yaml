# 0.0125 m spacing over 2.0 m x 1.2 m.
rows: 161
cols: 97
