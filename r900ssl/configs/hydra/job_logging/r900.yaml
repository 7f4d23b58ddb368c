# Python logging of every entry point: messages to the console (SLURM captures it; run folders keep their own
# metrics and configs), libraries' start-up chatter left out.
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
  OpenGL.acceleratesupport:  # PyOpenGL says at INFO that its optional C accelerator is not installed
    level: WARNING
disable_existing_loggers: false
