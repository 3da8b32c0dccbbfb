"""Prediction: the open-loop dynamics (reference and compiled kernel), the GPB1 goal estimator, the
Predictor with its input rules and file formats, ONNX export and the low-latency set-up.
Imports learn, data, world and the bottom modules; never the training code (checked by import-linter)."""
