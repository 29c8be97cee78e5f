# DELTA with the paper's settings (Table "Main Policy, Control, and DELTA Settings").
# The map shape (map_rows, map_cols, map_length_x, map_length_y) is passed at instantiate time.
label: DELTA   # row name in the tables and figures (not a constructor option)
_target_: deltaloco.models.delta.DeltaEncoder
num_layers: 3          # L
embed_dim: 64          # D
num_heads: 4           # N_h
num_points: 8          # K per head
scout_patch: 3         # P_s
final_patch: 9         # P
centre_patch: 3
patch_step: 0.08       # [m], independent of map resolution
offset_scale: 0.25     # gamma [m]
query_hidden: []       # MLP_q = one Linear(48, 64) + LN (see docs/encoders.md: matches 4.496 MFLOPs)
scout_hidden: [64]
refine_hidden: [64]    # MLP_r
centre_hidden: [64]    # f_c
context_hidden: []     # f_ctx = one Linear(72, 61) + ELU
final_hidden: [64]     # plain 9x9 MLP, used only when adaptive_patch is false
ffn_hidden: [256]
activation: elu
reference_jitter: 0.1  # base-grid perturbation, fraction of the grid spacing
reference_seed: 0
scout_refinement: true
adaptive_patch: true
deformable: true
# How the map is sampled: reference (grid_sample; exports), fused (warp kernels, the same function;
# docs/encoders.md) or auto (fused on cuda, reference elsewhere). Inherited by the ablations; a resumed
# run takes it from the resuming command.
sampler: auto
