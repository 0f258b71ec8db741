"""gcf export: checkpoint -> one self-contained, verified ONNX file with its facts inside."""
