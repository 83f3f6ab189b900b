"""Stable-Baselines3 training of detection policies (``python -m train``). Not implemented yet: it
comes with the training issue, once the batched environment exists. Install with ``.[train]``."""
