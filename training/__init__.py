"""trailer-twin: training."""
