"""Hand-written fast paths."""
