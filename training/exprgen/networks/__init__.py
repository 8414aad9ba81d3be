"""The networks of ExprGen (paper section 4.1), their training, evaluation and ONNX export.

The HCNN (hcnn.py) classifies a face crop into the seven expression classes; its trained weights start the
later networks.
"""
