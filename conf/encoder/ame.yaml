# Dense attention-based map encoding (AME) baseline; sizes reproduce the paper's FLOPs (docs/encoders.md).
_target_: deltaloco.models.ame.AmeEncoder
embed_dim: 64
num_heads: 16
cnn_channels: [16]
kernel_size: 5
activation: elu
