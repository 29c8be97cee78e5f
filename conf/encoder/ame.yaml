# Dense attention-based map encoding (AME) baseline; sizes reproduce the paper's FLOPs (docs/encoders.md).
label: AME   # row name in the tables and figures (not a constructor option)
_target_: deltaloco.models.ame.AmeEncoder
embed_dim: 64
num_heads: 16
cnn_channels: [16]
kernel_size: 5
activation: elu
# How the training forward computes the attention, the same function to rounding (docs/encoders.md):
# reference (einsums; exports), fused (one K/V product + scaled_dot_product_attention) or folded
# (no keys or values: the query folded through W_k, the weights pool the tokens, then W_v).
attention: reference
