# python -m deltaloco.export run=<run dir | checkpoint> [key=value ...] (docs/export.md): the deterministic
# actor as policy.onnx + policy.pt (TorchScript) + policy.json, checked against PyTorch before writing.
run: ???             # run directory (its latest checkpoint) or <run>/checkpoints/model_<it>.pt
out: null            # output folder (null: <run dir>/export)
opset: 17            # ONNX opset, 16..20
force: false         # overwrite an existing export
stamp: false         # if the folder exists, write <out>-<stamp>/ instead (not with force)
latency: false       # also time batch-1 CPU inference of both files and write latency.json (a benchmark)
latency_runs: 1000   # timed inferences per backend
latency_warmup: 50   # untimed inferences first
latency_threads: 1   # CPU threads per backend
