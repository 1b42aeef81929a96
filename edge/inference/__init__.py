"""The models as data: ``manifest`` (what an exported ONNX file expects), ``models`` (the
checked model set the edge runs), ``backends`` (onnxruntime) and ``openvino`` (the optional
OpenVINO backend, imported only when chosen)."""
