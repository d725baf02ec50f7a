# Hydra's stdout logging (messages only, to stdout) without PyOpenGL's import-time INFO notice, which MuJoCo's
# import (through TorchRL) would print into every run's stdout, ahead of its results
version: 1
formatters:
  simple:
    format: '%(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: simple
    stream: ext://sys.stdout
root:
  level: INFO
  handlers: [console]
loggers:
  OpenGL:
    level: WARNING
disable_existing_loggers: false
