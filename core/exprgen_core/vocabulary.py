"""The names every part of ExprGen agrees on."""

# The seven expression classes, in the order of every network's outputs, the manifest's `classes` and the
# rating studies' labels (the paper's six basic emotions and neutral, alphabetical).
EXPRESSIONS = ("anger", "disgust", "fear", "joy", "neutral", "sadness", "surprise")

# How a character's rig is made from a face: ExprGen's networks, or the least-squares baseline that only
# follows the face's shape.
METHODS = ("exprgen", "geometric")
