"""DiscoNet and the baselines of the paper, in pure PyTorch (nothing here reads files)."""
