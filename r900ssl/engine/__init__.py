"""Training engine shared by every objective and policy head: one trainer, many objectives."""
