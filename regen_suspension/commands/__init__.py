"""Sub-commands of the ``regen-suspension`` CLI, one module each with ``register(subparsers)``.

Helpers for argument validation shared by every command live in :mod:`.args`.
"""
