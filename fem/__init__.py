"""Finite-element shell model of the extensor apparatus (see issue tracker: in progress)."""
__all__: list[str] = []
