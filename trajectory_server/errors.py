"""The one exception type of the numerical core."""


class TrajectoryError(ValueError):
    """A goal that cannot be planned.

    The message names the field, the knot or segment index, the joint and the value that failed.
    The same facts are kept as attributes so that the node can report them on its status topic:
    ``reason`` (a short code such as ``"velocity_limit"``), ``field``, ``index``, ``joint``,
    ``value`` and ``limit`` (``None`` where they do not apply).
    """

    def __init__(self, message, *, reason="invalid_input", field=None, index=None,
                 joint=None, value=None, limit=None):
        super().__init__(message)
        self.reason = reason
        self.field = field
        self.index = index
        self.joint = joint
        self.value = value
        self.limit = limit
