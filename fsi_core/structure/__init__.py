"""Structural models: modal models and integrators (Eq. 8), the fairing shell FE model, Nastran import."""

from .modal import ModalModel

__all__ = ["ModalModel"]
