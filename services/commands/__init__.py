"""The ``stepopt`` commands, one module each; :mod:`services.cli` dispatches to them."""
