# BYOL: Grill et al., "Bootstrap Your Own Latent", NeurIPS 2020 (my_r900.MyBYOL). Every key is a keyword
# argument of the registered class, with its default; the views recipe is MoCo v3's (2 views).
name: my_byol  # registry name in r900ssl.objectives.OBJECTIVES (registered by plugins=[my_r900])
momentum: 0.99  # base decay of the EMA target, raised to 1 by a per-step cosine (BYOL: 0.996)
hidden_dim: 4096  # hidden width of projector and predictor MLPs (BYOL Sec. 3.3)
out_dim: 256  # projection size (BYOL Sec. 3.3)
