# Weights & Biases (plus TensorBoard files). mode: auto = online only when logged in, else offline.
class_name: deltaloco.rl.logging:WandbWriter
project_name: deltaloco
mode: auto
