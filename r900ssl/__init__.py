"""r900ssl: random-exploration data for robot imitation learning (the R900 study, reproduced)."""

__version__ = "0.1.0"
