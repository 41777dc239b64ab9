"""Output helpers every layer may use: atomic file writers, NaN-free JSON, short class names."""
