"""Control laws, one module each, and the measurement they consume."""
