"""The 3-vector helpers' home before issue 28: a re-export of the public ``granular_fw.contact.vec``."""

from .vec import add, axpy, cross, dot, norm, normalize, rotate, scale, sub  # noqa: F401

__all__ = ["add", "axpy", "cross", "dot", "norm", "normalize", "rotate", "scale", "sub"]
