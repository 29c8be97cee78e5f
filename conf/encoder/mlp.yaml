# MLP baseline on the flattened normalised map.
_target_: deltaloco.models.mlp_encoder.MlpEncoder
embed_dim: 64
hidden: [256, 128]
activation: elu
