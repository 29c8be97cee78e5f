# No external log writer; metrics.csv, status.json and checkpoints are written regardless.
class_name: deltaloco.rl.logging:NullWriter
