"""Hand-written fast paths that stand in for TorchRL pieces with the same results (unified.fast.collector)."""
