"""Robot and object models and the N-world builder."""
