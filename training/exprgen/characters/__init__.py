"""The character generator: stylized heads with FACS-like rigs, written as glTF binaries."""
