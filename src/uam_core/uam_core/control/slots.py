"""Attributes over a block's small float arrays: its state ``_s`` and its gains ``_p``.

A control block's state and gains live in float arrays (laid out in
uam_core.kernels.loops_fast) so that its compiled kernel and its readable Python objects
share them: a property here reads and writes one element as a Python float, exactly.
"""

from __future__ import annotations


def state_slot(i: int, doc: str) -> property:
    """Return a float attribute stored at ``self._s[i]``.

    :param i: the element's index in the state array.
    :param doc: the attribute's docstring (its meaning and unit).
    :return: the property.
    """
    def get(self) -> float:
        return float(self._s[i])

    def put(self, value: float) -> None:
        self._s[i] = value

    return property(get, put, doc=doc)


def param_slot(i: int, doc: str, kind=float) -> property:
    """Return an attribute of type ``kind`` (float or bool) stored at ``self._p[i]``.

    :param i: the element's index in the parameter array.
    :param doc: the attribute's docstring (its meaning and unit).
    :param kind: ``float`` or ``bool``, the type read back.
    :return: the property.
    """
    def get(self):
        return kind(self._p[i])

    def put(self, value) -> None:
        self._p[i] = value

    return property(get, put, doc=doc)
