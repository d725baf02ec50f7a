# CSV plus a Weights & Biases run in RUN/wandb/, offline by default (pip install 'unified[wandb]');
# logger.wandb.mode=online streams it to your W&B account (`wandb login` first).
name: wandb
wandb:
  enabled: true
