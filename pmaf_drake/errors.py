"""Error types with messages a user can act on."""


class ScenarioError(ValueError):
    """A scenario field has a bad value.

    ``field`` is the dotted path of the field (``obstacles[2].radii``), ``problem`` says what is wrong.
    """

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        super().__init__(f"scenario field '{field}': {problem}")


class SensorError(RuntimeError):
    """A sensor or upstream system delivered unusable data (NaN, wrong shape)."""
