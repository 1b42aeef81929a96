"""The models as data: ``manifest`` (what an exported ONNX file expects), ``models`` (the
checked model set the edge runs), ``backends`` (onnxruntime), ``openvino`` (the optional
OpenVINO backend, imported only when chosen) and ``cpu`` (the CPU's vector extensions and the
precision that pays on it)."""
