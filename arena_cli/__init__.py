"""The ``arena`` command: the top layer, which puts every other package together."""
