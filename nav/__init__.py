"""trailer-twin: nav."""
