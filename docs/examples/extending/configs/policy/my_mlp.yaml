# A deterministic MLP head (my_r900.MyMLPPolicy) on a frozen encoder, sized for a CPU run.
name: my_mlp  # registry name in r900ssl.policies.POLICIES (registered by plugins=[my_r900])
encoder:  # the image encoder under the head; `encoder=<name>` and encoder.* on the command line replace it
  name: resnet_tiny  # r900ssl.encoders name
  checkpoint: null  # pre-trained weights (local file); null = random init
  freeze: true  # frozen encoder (requires_grad False + eval mode)
  kwargs: {}  # extra build_encoder arguments
hidden_dim: 64  # MLP width
normalizer_mode: minmax  # action/proprio normalisation fitted on the training set: minmax | gaussian | identity
train:  # optimisation (the trainer config of train_policy.yaml reads these)
  optimizer: adam  # Adam
  lr: 1.0e-3  # learning rate
  weight_decay: 0.0  # L2 weight decay
  batch_size: 32  # windows per step
  max_steps: 20  # steps
