"""Training and evaluating alignment models on a data set's cached features."""
