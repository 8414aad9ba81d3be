"""ExprGen: learning to generate 3D stylized character expressions from humans."""

__version__ = "0.1.0"
