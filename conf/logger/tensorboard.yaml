# CSV plus TensorBoard event files in RUN/tensorboard/: `tensorboard --logdir RUN/tensorboard` (pip install 'unified[tensorboard]').
name: tensorboard
tensorboard:
  enabled: true
