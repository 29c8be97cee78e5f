# 0.08 m spacing over 2.0 m x 1.2 m (= map/std). Merged over the map group's option by sweeps/resolution.yaml.
rows: 26
cols: 16
