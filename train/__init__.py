"""Training system: CLI, configs, trainers (one module per algorithm), checkpoints, export."""
