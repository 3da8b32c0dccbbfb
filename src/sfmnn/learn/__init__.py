"""Learning: network features, Net1/Net2, the model file (no optimiser), training and recipes.
Imports data, world and the bottom modules."""
