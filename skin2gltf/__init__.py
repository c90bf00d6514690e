"""skin2gltf: skeleton rigs to animated, skinned glTF 2.0."""

__version__ = "0.1.0"
