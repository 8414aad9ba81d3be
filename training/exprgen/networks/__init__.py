"""The networks of ExprGen (paper sections 4.1 to 4.2.2), as nn.Modules, with their evaluation and ONNX export.

The HCNN (hcnn.py) classifies a face crop into the seven expression classes; its trained weights start the
later networks. They are trained by exprgen.stages.
"""
