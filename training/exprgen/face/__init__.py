"""Face detection and alignment for photos, the same in Python and in the browser (web/src/face/).

Entry points: `exprgen.face.images.load_image` and `exprgen.face.pipeline.FacePipeline`; the whole pipeline
is described in docs/face-pipeline.md. (Nothing is imported here, so `exprgen --help` stays quick.)
"""
