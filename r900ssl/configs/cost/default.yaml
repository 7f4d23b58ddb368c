# Hourly rates of paper Tab. I and Tab. VII (USD); U.S. reference points, change them for your site.
hardware_usd_per_h: 0.06  # robot electricity (UR10e at $0.1747/kWh)
inference_usd_per_h: 0.04  # GPU running the data-collection policy (RTX 3070); policy stages only
labour_usd_per_h: 25.0  # human demonstrator; human demonstrations only
gpu_usd_per_h: 3.0  # training GPU-hour (A100 cloud price, Tab. VII)
