"""Task families: the contract every stage is parametrised by, and the built-in families.

Importing this package imports nothing heavy (no MiniGrid, no numba): the modules are imported where used,
:func:`gan_transfer.families.registry.get_family` resolves a family by name.
"""
