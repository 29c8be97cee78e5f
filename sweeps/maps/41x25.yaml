# 0.05 m spacing over 2.0 m x 1.2 m (= map/high).
rows: 41
cols: 25
