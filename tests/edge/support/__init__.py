"""Helpers shared by the edge tests: test frames, small ONNX models, a cloud stub, publishers."""
