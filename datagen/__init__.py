"""trailer-twin: datagen."""
