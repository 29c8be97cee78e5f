# TensorBoard event files in the run directory (rsl-rl's SummaryWriter): every metrics.csv column.
class_name: tensorboard
