"""navlit: the algorithms of *Towards Better Navigation* (V. Dhiman), as a tested package.

Subpackages follow the thesis' chapters; ``config``, ``datasets``, ``viz``, ``experiments`` and
``bench`` are shared. Import chapter subpackages explicitly (``from navlit import mapping``).
"""

__version__ = "0.1.0"
